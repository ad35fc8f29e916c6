# Hardy-multiquadric RBF metamodel.
prestretch_library(surrogate
  SOURCES rbf.cpp
  HEADERS rbf.hpp
  PUBLIC_LIBS prestretch::doe Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_LIBS NLopt::nlopt)
# Lets the compiler vectorise std::sqrt in the batch prediction kernel (errno is never read).
target_compile_options(prestretch_surrogate PRIVATE -fno-math-errno)
