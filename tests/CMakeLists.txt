find_package(GTest REQUIRED)
include(GoogleTest)

# prestretch_test(NAME SOURCES a.cpp ... LIBS prestretch::doe ...)
function(prestretch_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE GTest::gtest_main ${ARG_LIBS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
                       WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
                       PROPERTIES LABELS "${ARG_LABELS}")
endfunction()

# The command-line tool is exercised by shell scripts: prestretch_cli_test(NAME script.sh)
function(prestretch_cli_test name script)
  add_test(NAME ${name} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${script} $<TARGET_FILE:prestretch>
           ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES LABELS cli)
endfunction()

add_test(NAME layering COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.sh ${PROJECT_SOURCE_DIR})

add_test(NAME readme_packages COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_readme_packages.sh ${PROJECT_SOURCE_DIR})

# --- doe ---
prestretch_test(test_design_table SOURCES test_design_table.cpp LIBS prestretch::doe)
prestretch_test(test_doe_sobol SOURCES test_doe_sobol.cpp LIBS prestretch::doe)
prestretch_test(test_doe_sampling SOURCES test_doe_sampling.cpp LIBS prestretch::doe)
prestretch_cli_test(cli_doe cli_doe.sh)

# --- surrogate ---
prestretch_test(test_rbf SOURCES test_rbf.cpp LIBS prestretch::surrogate)
prestretch_cli_test(cli_surrogate cli_surrogate.sh)

# --- sensitivity, optimizer, backends ---
prestretch_test(test_backends SOURCES test_backends.cpp LIBS prestretch::backends)
prestretch_test(test_sobol SOURCES test_sobol.cpp LIBS prestretch::sensitivity prestretch::fe_backend)
prestretch_test(test_optimizer SOURCES test_optimizer.cpp LIBS prestretch::optimizer)
prestretch_cli_test(cli_sobol cli_sobol.sh)
prestretch_cli_test(cli_optimize cli_optimize.sh)
# The main job's example runs end to end (DOE -> RBF -> Sobol -> SLSQP).
add_test(NAME example_ishigami COMMAND prestretch_example_ishigami)
set_tests_properties(example_ishigami PROPERTIES PASS_REGULAR_EXPRESSION "F_FM = " LABELS example)

# --- fe core ---
prestretch_test(test_fe_solver SOURCES test_fe_solver.cpp LIBS prestretch::fe)
prestretch_test(test_fe_linear_solver SOURCES test_fe_linear_solver.cpp LIBS prestretch::fe)
if(OpenMP_CXX_FOUND)
  target_link_libraries(test_fe_linear_solver PRIVATE OpenMP::OpenMP_CXX Threads::Threads)
  target_compile_definitions(test_fe_linear_solver PRIVATE PRESTRETCH_HAVE_OPENMP)
endif()
add_test(NAME blas_kernels_forced COMMAND test_fe_linear_solver --gtest_filter=FeLinearSolver.BlasKernelsAreOpenBlasChoice)
set_tests_properties(blas_kernels_forced PROPERTIES ENVIRONMENT OPENBLAS_CORETYPE=Prescott)
prestretch_test(test_fe_surface_contact SOURCES test_fe_surface_contact.cpp LIBS prestretch::fe)
prestretch_test(test_fe_transfer SOURCES test_fe_transfer.cpp LIBS prestretch::fe)
prestretch_test(test_fe_solver_problem_file SOURCES test_fe_solver_problem_file.cpp LIBS prestretch::fe)
prestretch_cli_test(test_fe_cli test_fe_cli.sh)
prestretch_test(test_fe_material SOURCES test_fe_material.cpp LIBS prestretch::fe)
prestretch_test(test_fe_mesh SOURCES test_fe_mesh.cpp LIBS prestretch::fe)
prestretch_test(test_fe_vtu SOURCES test_fe_vtu.cpp LIBS prestretch::fe)
prestretch_test(test_fe_output_fields SOURCES test_fe_output_fields.cpp LIBS prestretch::fe)
prestretch_test(test_fe_homogeneous SOURCES test_fe_homogeneous.cpp LIBS prestretch::fe)
prestretch_test(test_fe_locking SOURCES test_fe_locking.cpp support/calculix.cpp LIBS prestretch::fe LABELS slow)

# --- elbow (line-of-action yardstick) ---
prestretch_test(test_line_of_action SOURCES test_line_of_action.cpp LIBS prestretch::backends)

# --- arm ---
prestretch_test(test_arm_contact SOURCES test_arm_contact.cpp LIBS prestretch::fe)
prestretch_test(test_arm_protocol SOURCES test_arm_protocol.cpp LIBS prestretch::arm LABELS slow)
prestretch_test(test_arm_coarse_protocol SOURCES test_arm_coarse_protocol.cpp LIBS prestretch::arm LABELS slow)
prestretch_test(test_arm_geometry SOURCES test_arm_geometry.cpp LIBS prestretch::arm)
prestretch_test(test_arm_backend SOURCES test_arm_backend.cpp LIBS prestretch::arm)
prestretch_test(test_arm_geometry_fine SOURCES test_arm_geometry_fine.cpp LIBS prestretch::arm LABELS slow)
prestretch_cli_test(cli_arm cli_arm.sh)

# --- study ---
prestretch_cli_test(example_elbow example_elbow.sh)
prestretch_test(test_study_file SOURCES test_study_file.cpp LIBS prestretch::study)
prestretch_test(test_store SOURCES test_store.cpp LIBS prestretch::study SQLite::SQLite3)
prestretch_test(test_command_backend SOURCES test_command_backend.cpp LIBS prestretch::fe_backend)
prestretch_test(test_study_end_to_end SOURCES test_study_end_to_end.cpp LIBS prestretch::study)
prestretch_cli_test(test_study_cli test_study_cli.sh)
prestretch_cli_test(test_study_resume test_study_resume.sh)
prestretch_cli_test(test_study_calculix test_study_calculix.sh)
prestretch_cli_test(test_study_mpi test_study_mpi.sh)
