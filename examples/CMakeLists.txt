# Small, focused example programs.
add_executable(prestretch_example_ishigami ishigami/main.cpp)
target_link_libraries(prestretch_example_ishigami PRIVATE prestretch::doe prestretch::surrogate prestretch::sensitivity
                      prestretch::optimizer prestretch::fe_backend)
add_executable(prestretch_example_arm_sweep arm_sweep/main.cpp)
target_link_libraries(prestretch_example_arm_sweep PRIVATE prestretch::arm)
