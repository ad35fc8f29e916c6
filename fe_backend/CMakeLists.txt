# FE core (fe/), the embedded elbow model (arm/) and the Backend implementations.
add_subdirectory(fe)

# Backend implementations and make_backend() (analytic, batch command, model).
set(fe_backend_sources backend.cpp registry.cpp analytic.cpp batch_command.cpp)
set(fe_backend_headers backend.hpp analytic.hpp batch_command.hpp surrogate_backend.hpp)
set(fe_backend_private_libs)
if(TARGET prestretch_surrogate)
  list(APPEND fe_backend_sources surrogate_backend.cpp)
  list(APPEND fe_backend_private_libs prestretch::surrogate)
endif()
prestretch_library(fe_backend
  SOURCES ${fe_backend_sources}
  HEADERS ${fe_backend_headers}
  PUBLIC_LIBS prestretch::doe nlohmann_json::nlohmann_json
  PRIVATE_LIBS ${fe_backend_private_libs})
target_sources(prestretch_fe_backend PRIVATE command.cpp)  # per-point external solver (study owner)
if(TARGET prestretch_surrogate)
  target_link_libraries(prestretch_fe_backend PUBLIC prestretch::surrogate)
  target_compile_definitions(prestretch_fe_backend PRIVATE PRESTRETCH_HAVE_SURROGATE=1)
endif()
add_subdirectory(arm)
