# General finite-strain FE core. Never includes the arm model.
prestretch_library(fe
  SOURCES problem.cpp assembly.cpp cholmod_solver.cpp solver.cpp material.cpp mesh.cpp vtu.cpp fibre_reference.cpp contact.cpp surface_contact.cpp forces.cpp laplace.cpp problem_file.cpp output_fields.cpp transfer.cpp
  HEADERS material.hpp mesh.hpp problem.hpp solver.hpp assembly.hpp cholmod_solver.hpp vtu.hpp fibre_reference.hpp contact.hpp surface_contact.hpp forces.hpp laplace.hpp problem_file.hpp output_fields.hpp transfer.hpp
  PUBLIC_LIBS Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_LIBS SUNDIALS::kinsol_shared SUNDIALS::nvecserial_shared CHOLMOD::CHOLMOD Threads::Threads tomlplusplus::tomlplusplus ${CMAKE_DL_LIBS})
# Only to switch off CHOLMOD's fixed-size OpenMP regions around its calls (cholmod_solver.cpp).
if(OpenMP_CXX_FOUND)
  target_link_libraries(prestretch_fe PRIVATE OpenMP::OpenMP_CXX)
  target_compile_definitions(prestretch_fe PRIVATE PRESTRETCH_HAVE_OPENMP)
  # Serial OpenMP regions run inline instead of as teams of one (libgomp only; cholmod_solver.cpp).
  option(PRESTRETCH_INLINE_SERIAL_OPENMP "Run CHOLMOD's serialized OpenMP regions as plain calls (libgomp)" ON)
  if(PRESTRETCH_INLINE_SERIAL_OPENMP AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_definitions(prestretch_fe PRIVATE PRESTRETCH_INLINE_SERIAL_OPENMP)
  endif()
endif()
