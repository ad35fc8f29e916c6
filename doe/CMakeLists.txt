prestretch_library(doe
  SOURCES design.cpp table.cpp
  HEADERS design.hpp table.hpp
  PUBLIC_LIBS Eigen3::Eigen)
