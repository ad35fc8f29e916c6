// Sobol' sequence: published first points, an independent brute-force construction from the
// definition, the Joe-Kuo table's own invariants and the (t,m,s)-net properties.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <vector>

#include "doe/sobol_sequence.hpp"

using prestretch::doe::sobol_max_dimensions;
using prestretch::doe::sobol_polynomial;
using prestretch::doe::sobol_sequence;

namespace {

// Polynomial arithmetic over GF(2), polynomials as bit masks (bit k = coefficient of x^k).
std::uint64_t mulmod(std::uint64_t a, std::uint64_t b, std::uint64_t mod, int degree) {
  std::uint64_t r = 0;
  while (b) {
    if (b & 1) r ^= a;
    b >>= 1;
    a <<= 1;
    if (a >> degree & 1) a ^= mod;
  }
  return r;
}
std::uint64_t powmod_x(std::uint64_t e, std::uint64_t mod, int degree) {
  std::uint64_t result = 1, base = 2 % mod;
  if (degree == 1) base = 1;  // x == 1 mod (x + 1)
  while (e) {
    if (e & 1) result = mulmod(result, base, mod, degree);
    base = mulmod(base, base, mod, degree);
    e >>= 1;
  }
  return result;
}
std::vector<std::uint64_t> prime_factors(std::uint64_t n) {
  std::vector<std::uint64_t> f;
  for (std::uint64_t p = 2; p * p <= n; ++p)
    if (n % p == 0) {
      f.push_back(p);
      while (n % p == 0) n /= p;
    }
  if (n > 1) f.push_back(n);
  return f;
}

// Brute force from the definition, natural (not Gray-code) order:
// x_i = XOR over the set bits k of i of v_k, with m_k from the recurrence written out as
// integers (Bratley & Fox 1988), each x kept as an exact fraction with denominator 2^bits.
std::vector<double> brute_force_coordinate(int dimension, int n, int bits) {
  std::vector<std::uint64_t> m(static_cast<std::size_t>(bits + 1));
  if (dimension == 1) {
    for (int k = 1; k <= bits; ++k) m[k] = 1;
  } else {
    const auto p = sobol_polynomial(dimension);
    const int s = p.degree;
    std::vector<int> coeff(static_cast<std::size_t>(s + 1));  // coeff[j] = a_j, a_0 = a_s = 1
    coeff[0] = 1;
    coeff[s] = 1;
    for (int j = 1; j < s; ++j) coeff[j] = (p.a >> (s - 1 - j)) & 1;
    for (int k = 1; k <= bits; ++k) {
      if (k <= s) {
        m[k] = p.m[k - 1];
        continue;
      }
      std::uint64_t value = m[k - s];  // the trailing m_(k-s) term
      for (int j = 1; j <= s; ++j)
        if (coeff[j]) value ^= (std::uint64_t{1} << j) * m[k - j];
      m[k] = value;
    }
  }
  std::vector<double> x(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    std::uint64_t acc = 0;  // numerator over 2^bits
    for (int k = 1; k <= bits; ++k)
      if ((i >> (k - 1)) & 1) acc ^= m[k] << (bits - k);
    x[i] = std::ldexp(static_cast<double>(acc), -bits);
  }
  return x;
}

// Every 1-D projection of the first 2^m points has exactly one point per interval [k 2^-m, (k+1) 2^-m).
void expect_one_per_dyadic_interval(const Eigen::MatrixXd& p, int m) {
  const int n = 1 << m;
  for (Eigen::Index j = 0; j < p.cols(); ++j) {
    std::vector<int> count(static_cast<std::size_t>(n), 0);
    for (int i = 0; i < n; ++i) {
      const double x = p(i, j);
      ASSERT_GE(x, 0.0);
      ASSERT_LT(x, 1.0);
      ++count[static_cast<std::size_t>(std::floor(x * n))];
    }
    for (int k = 0; k < n; ++k) ASSERT_EQ(count[k], 1) << "dimension " << j + 1 << " interval " << k;
  }
}

// (0,m,2)-net: every elementary box [a 2^-k, (a+1) 2^-k) x [b 2^-(m-k), (b+1) 2^-(m-k)) holds one point.
void expect_0m2_net(const Eigen::MatrixXd& p, int m) {
  const int n = 1 << m;
  for (int k = 0; k <= m; ++k) {
    std::vector<int> count(static_cast<std::size_t>(n), 0);
    for (int i = 0; i < n; ++i) {
      const int a = static_cast<int>(std::floor(p(i, 0) * (1 << k)));
      const int b = static_cast<int>(std::floor(p(i, 1) * (1 << (m - k))));
      ++count[static_cast<std::size_t>(a * (1 << (m - k)) + b)];
    }
    for (int c = 0; c < n; ++c) ASSERT_EQ(count[c], 1) << "m = " << m << " k = " << k;
  }
}

}  // namespace

TEST(SobolSequence, FirstPointsEqualPublishedValues) {
  // Joe & Kuo's sample output (and Bratley & Fox 1988) for the first three dimensions.
  const double expected[8][3] = {{0, 0, 0},           {0.5, 0.5, 0.5},       {0.75, 0.25, 0.25},
                                 {0.25, 0.75, 0.75},  {0.375, 0.375, 0.625}, {0.875, 0.875, 0.125},
                                 {0.625, 0.125, 0.875}, {0.125, 0.625, 0.375}};
  const auto p = sobol_sequence(8, 3, false, 0);
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_EQ(p(i, j), expected[i][j]) << i << "," << j;
}

TEST(SobolSequence, JoeKuoTableIsConsistent) {
  ASSERT_GE(sobol_max_dimensions(), 64);
  std::set<std::pair<int, std::uint32_t>> seen;
  int previous_degree = 1;
  for (int d = 2; d <= sobol_max_dimensions(); ++d) {
    const auto p = sobol_polynomial(d);
    const int s = p.degree;
    ASSERT_GE(s, previous_degree) << d;  // the table lists polynomials by increasing degree
    previous_degree = s;
    ASSERT_LT(p.a, 1u << (s - 1)) << d;
    ASSERT_TRUE(seen.insert({s, p.a}).second) << "polynomial repeated at d = " << d;
    for (int k = 1; k <= s; ++k) {
      EXPECT_EQ(p.m[k - 1] % 2, 1u) << "d = " << d << " m_" << k << " is even";
      EXPECT_LT(p.m[k - 1], 1u << k) << "d = " << d << " m_" << k;
    }
    // The polynomial x^s + a_1 x^(s-1) + ... + 1 must be primitive: x has order 2^s - 1.
    std::uint64_t poly = (std::uint64_t{1} << s) | 1u | (std::uint64_t{p.a} << 1);
    const std::uint64_t order = (std::uint64_t{1} << s) - 1;
    ASSERT_EQ(powmod_x(order, poly, s), 1u) << "d = " << d;
    for (auto q : prime_factors(order))
      EXPECT_NE(powmod_x(order / q, poly, s), 1u) << "d = " << d << " polynomial not primitive";
  }
}

TEST(SobolSequence, MatchesBruteForceDefinition) {
  // Gray-code order visits the same point set in every block of 2^m points.
  const int m = 10, n = 1 << m;
  const int d = sobol_max_dimensions();
  const auto p = sobol_sequence(n, d, false, 0);
  for (int j = 0; j < d; ++j) {
    auto reference = brute_force_coordinate(j + 1, n, 32);
    std::vector<std::pair<double, double>> ours, theirs;
    // Compare 2-D point sets (this coordinate paired with the first one) so the pairing of
    // coordinates is checked as well, not just the marginal values.
    const auto first = brute_force_coordinate(1, n, 32);
    for (int i = 0; i < n; ++i) {
      ours.emplace_back(p(i, 0), p(i, j));
      theirs.emplace_back(first[i], reference[i]);
    }
    std::sort(ours.begin(), ours.end());
    std::sort(theirs.begin(), theirs.end());
    ASSERT_EQ(ours, theirs) << "dimension " << j + 1;
  }
}

TEST(SobolSequence, NetPropertyUnscrambled) {
  for (int m = 1; m <= 11; ++m) {
    const auto p = sobol_sequence(1 << m, sobol_max_dimensions(), false, 0);
    expect_one_per_dyadic_interval(p, m);
    expect_0m2_net(p, m);
  }
}

TEST(SobolSequence, NetPropertyScrambled) {
  for (std::uint64_t seed : {1u, 2u, 12345u})
    for (int m = 1; m <= 11; ++m) {
      const auto p = sobol_sequence(1 << m, sobol_max_dimensions(), true, seed);
      expect_one_per_dyadic_interval(p, m);
      expect_0m2_net(p, m);
    }
}

TEST(SobolSequence, ScrambleIsSeededAndDeterministic) {
  const auto a = sobol_sequence(256, 20, true, 7);
  const auto b = sobol_sequence(256, 20, true, 7);
  const auto c = sobol_sequence(256, 20, true, 8);
  EXPECT_TRUE((a.array() == b.array()).all());
  EXPECT_GT((a - c).cwiseAbs().maxCoeff(), 0.01);
  // Scrambling moves the origin away and leaves the sample mean close to 1/2 (a randomized
  // QMC estimate of the integral of x with error O(n^-1 log n)).
  EXPECT_NE(a(0, 0), 0.0);
  for (int j = 0; j < 20; ++j) EXPECT_NEAR(a.col(j).mean(), 0.5, 0.01);
}

TEST(SobolSequence, RejectsBadArguments) {
  EXPECT_THROW(sobol_sequence(-1, 2, false, 0), std::invalid_argument);
  EXPECT_THROW(sobol_sequence(4, 0, false, 0), std::invalid_argument);
  EXPECT_THROW(sobol_sequence(4, sobol_max_dimensions() + 1, false, 0), std::invalid_argument);
  EXPECT_EQ(sobol_sequence(0, 3, true, 1).rows(), 0);
}
