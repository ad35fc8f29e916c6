# Benchmarks: programs that print numbers. Not run by ctest.
