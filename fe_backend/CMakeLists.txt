# FE core (fe/), the embedded elbow model (arm/) and the Backend implementations.
add_subdirectory(fe)

# Backend implementations (analytic, batch command, model, per-point command).
prestretch_library(fe_backend
  SOURCES backend.cpp analytic.cpp batch_command.cpp surrogate_backend.cpp
  HEADERS backend.hpp analytic.hpp batch_command.hpp surrogate_backend.hpp
  PUBLIC_LIBS prestretch::doe prestretch::surrogate nlohmann_json::nlohmann_json)
target_sources(prestretch_fe_backend PRIVATE command.cpp)  # per-point external solver (study owner)
add_subdirectory(arm)

# make_backend(spec) knows every backend, the elbow models included.
prestretch_library(backends
  SOURCES registry.cpp
  HEADERS registry.hpp
  PUBLIC_LIBS prestretch::fe_backend prestretch::arm)
