prestretch_library(doe
  SOURCES design.cpp table.cpp sobol_sequence.cpp metrics.cpp phi_p.cpp sampling.cpp
  HEADERS design.hpp table.hpp sobol_sequence.hpp metrics.hpp phi_p.hpp sampling.hpp
  PUBLIC_LIBS Eigen3::Eigen)
