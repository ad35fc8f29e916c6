# Study runner: study file, store, workers, verification loop, report.
prestretch_library(study
  SOURCES study_file.cpp store.cpp runner.cpp analysis.cpp report.cpp distributed.cpp
  HEADERS study_file.hpp store.hpp runner.hpp analysis.hpp report.hpp distributed.hpp
  PUBLIC_LIBS prestretch::doe prestretch::fe_backend prestretch::backends prestretch::surrogate prestretch::sensitivity
              prestretch::optimizer nlohmann_json::nlohmann_json
  PRIVATE_LIBS tomlplusplus::tomlplusplus SQLite::SQLite3 Threads::Threads)
# mpirun -n N prestretch study run: optional, used when OpenMPI (libopenmpi-dev) is installed.
find_package(MPI COMPONENTS CXX QUIET)
if(MPI_CXX_FOUND)
  target_link_libraries(prestretch_study PRIVATE MPI::MPI_CXX)
  target_compile_definitions(prestretch_study PRIVATE PRESTRETCH_HAVE_MPI=1)
endif()
