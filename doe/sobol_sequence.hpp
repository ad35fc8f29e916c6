#pragma once
// Sobol' low-discrepancy sequence (Sobol' 1967) with the direction numbers of
// S. Joe and F. Y. Kuo, "Constructing Sobol sequences with better two-dimensional projections",
// SIAM J. Sci. Comput. 30 (2008) 2635-2654, file new-joe-kuo-6.21201 (first 161 dimensions).
#include <Eigen/Dense>
#include <array>
#include <cstdint>

namespace prestretch::doe {

// Largest dimension sobol_sequence() supports (dimension 1 is the van der Corput sequence,
// dimensions 2..161 are rows d = 2..161 of the Joe-Kuo table).
int sobol_max_dimensions();

// First n points of the Sobol' sequence in [0,1)^d, in Gray-code order (Antonov & Saleev 1979),
// 32 bits of resolution (n < 2^31 as an int). For n = 2^m the points form a (t,m,d)-net in base 2; the
// first two coordinates form a (0,m,2)-net.
//
// scramble == false: the plain sequence, point 0 is the origin.
// scramble == true: a random linear matrix scramble plus a random digital shift (Matousek,
// "On the L2-discrepancy for anchored boxes", J. Complexity 14 (1998) 527-556; Owen 2003):
// per dimension, the 32 binary digits are multiplied by a random lower-triangular binary matrix
// with unit diagonal and XOR-ed with a random 32-bit shift. Both are drawn from std::mt19937_64
// seeded with `seed`, so the result is deterministic for a seed. The scramble is a bijection on
// every dyadic interval level, hence it keeps the net (stratification) properties.
//
// Throws std::invalid_argument for n < 0, dimensions < 1 or > sobol_max_dimensions().
Eigen::MatrixXd sobol_sequence(int n, int dimensions, bool scramble, std::uint64_t seed);

// One row of the Joe-Kuo table: primitive polynomial x^s + a_1 x^(s-1) + ... + a_(s-1) x + 1
// over GF(2) of degree s, with its inner coefficients packed in `a` (a_1 is the most significant
// of s-1 bits), and the initial odd direction integers m_1..m_s (m_k < 2^k).
struct SobolPolynomial {
  int degree = 0;
  std::uint32_t a = 0;
  std::array<std::uint32_t, 18> m{};
};
// dimension in 2..sobol_max_dimensions() (1-based, as in the Joe-Kuo file).
SobolPolynomial sobol_polynomial(int dimension);

}  // namespace prestretch::doe
