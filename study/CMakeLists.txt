# Study runner: study file, store, workers, verification loop, report.
prestretch_library(study
  SOURCES study_file.cpp store.cpp runner.cpp analysis.cpp report.cpp
  HEADERS study_file.hpp store.hpp runner.hpp analysis.hpp report.hpp
  PUBLIC_LIBS prestretch::doe prestretch::fe_backend prestretch::surrogate prestretch::sensitivity
              prestretch::optimizer nlohmann_json::nlohmann_json
  PRIVATE_LIBS tomlplusplus::tomlplusplus SQLite::SQLite3 Threads::Threads)
