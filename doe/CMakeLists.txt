prestretch_library(doe
  SOURCES design.cpp table.cpp sobol_sequence.cpp
  HEADERS design.hpp table.hpp sobol_sequence.hpp
  PUBLIC_LIBS Eigen3::Eigen)
