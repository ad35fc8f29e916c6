# Sobol global sensitivity indices.
prestretch_library(sensitivity
  SOURCES sobol.cpp
  HEADERS sobol.hpp
  PUBLIC_LIBS Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_LIBS prestretch::doe)
