# Study runner: study file, store, workers, verification loop, report.
prestretch_library(study
  SOURCES study_file.cpp store.cpp
  HEADERS study_file.hpp store.hpp
  PUBLIC_LIBS prestretch::doe prestretch::fe_backend nlohmann_json::nlohmann_json
  PRIVATE_LIBS tomlplusplus::tomlplusplus SQLite::SQLite3 Threads::Threads)
