# Benchmarks: programs that print numbers. Not run by ctest.
add_executable(bench_sobol bench_sobol.cpp)
target_link_libraries(bench_sobol PRIVATE prestretch::sensitivity prestretch::fe_backend)
add_executable(bench_rbf bench_rbf.cpp)
target_link_libraries(bench_rbf PRIVATE prestretch::surrogate)
add_executable(bench_doe bench_doe.cpp)
target_link_libraries(bench_doe PRIVATE prestretch::doe)
add_executable(bench_study bench_study.cpp)
target_link_libraries(bench_study PRIVATE prestretch::study)
