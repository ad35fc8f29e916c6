# SLSQP on the metamodel.
prestretch_library(optimizer
  SOURCES slsqp.cpp
  HEADERS slsqp.hpp
  PUBLIC_LIBS prestretch::doe nlohmann_json::nlohmann_json
  PRIVATE_LIBS NLopt::nlopt)
