// The fields written per converged step (fe/output_fields.hpp) for a homogeneous deformation
// F = R U of a box, against their closed forms: λ_C = |F a0|, the current fibre R a0, J = det U,
// E = (U² − I)/2, and the fibre stresses of paper eqs. 4–5 at λ_s = λ_opt, where the active
// force–length factor is exactly 1.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/mesh.hpp"
#include "fe_backend/fe/output_fields.hpp"

namespace fe = prestretch::fe;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

const fe::VtuArray& array(const std::vector<fe::VtuArray>& arrays, const std::string& name) {
  for (const auto& a : arrays)
    if (a.name == name) return a;
  throw std::runtime_error("no array " + name);
}

}  // namespace

TEST(FeOutputFields, HomogeneousDeformationGivesTheClosedFormFields) {
  fe::Problem p;
  p.mesh = fe::box_mesh(Vector3d::Zero(), Vector3d(10, 10, 20), 2, 2, 3);
  fe::RegionSetup r;
  r.name = "solid";
  r.material = fe::MaterialParameters::muscle();
  r.fibre = Vector3d::UnitZ();
  p.regions = {r};
  p.steps = {fe::LoadStep{}};
  const fe::Assembler assembler(p);

  const double stretch = 1.2, prestretch = 0.1, activation = 0.5;   // λ_s = 1.3 = λ_opt
  const Matrix3d U = Vector3d(0.95, 0.9, stretch).asDiagonal();
  const Matrix3d R = Eigen::AngleAxisd(0.5, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Matrix3d F = R * U;
  fe::State state;
  state.displacement = (F - Matrix3d::Identity()) * p.mesh.nodes;
  state.loads.fibre = {fe::FibreLoad{prestretch, activation}};

  const fe::VtuData d = fe::solution_fields(assembler, state);
  const int m = p.mesh.num_tets();
  ASSERT_EQ(array(d.point_data, "displacement").values.size(), 3u * p.mesh.num_nodes());
  const fe::MaterialParameters& mat = r.material;
  const double ls = stretch + prestretch;
  const double S_passive = mat.C3 * (std::pow(ls, mat.C4) - 1.0) / (ls * ls);
  const double S_active = activation * mat.sigma_max / (ls * ls);
  const Vector3d a = R.col(2);
  const Matrix3d E = 0.5 * (U * U - Matrix3d::Identity());
  for (int e = 0; e < m; ++e) {
    EXPECT_NEAR(array(d.cell_data, "lambda_C").values[e], stretch, 1e-12);
    EXPECT_NEAR(array(d.cell_data, "lambda_s").values[e], ls, 1e-12);
    EXPECT_NEAR(array(d.cell_data, "J").values[e], U.determinant(), 1e-12);
    EXPECT_NEAR(array(d.cell_data, "S_passive").values[e], S_passive, 1e-12 * S_passive);
    EXPECT_NEAR(array(d.cell_data, "S_active").values[e], S_active, 1e-10 * S_active);
    EXPECT_EQ(array(d.cell_data, "activation").values[e], activation);
    EXPECT_EQ(array(d.cell_data, "region").values[e], 0.0);
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(array(d.cell_data, "fibre").values[3 * e + c], c == 2 ? 1.0 : 0.0, 1e-15);
      EXPECT_NEAR(array(d.cell_data, "fibre_current").values[3 * e + c], a[c], 1e-12);
    }
    const std::vector<double>& G = array(d.cell_data, "green_strain").values;
    const double voigt[6] = {E(0, 0), E(1, 1), E(2, 2), E(0, 1), E(1, 2), E(0, 2)};
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(G[6 * e + k], voigt[k], 1e-12);
  }
}

TEST(FeOutputFields, RegionsWithoutALoadAreUnloadedAndAShortDisplacementIsRefused) {
  fe::Problem p;
  p.mesh = fe::box_mesh(Vector3d::Zero(), Vector3d(1, 1, 1), 1, 1, 1);
  fe::RegionSetup r;
  r.name = "solid";
  r.fibre = Vector3d::UnitX();
  p.regions = {r};
  p.steps = {fe::LoadStep{}};
  const fe::Assembler assembler(p);
  fe::State state;
  state.displacement = Eigen::Matrix3Xd::Zero(3, p.mesh.num_nodes());
  const fe::VtuData d = fe::solution_fields(assembler, state);   // no fibre loads at all
  for (double v : array(d.cell_data, "lambda_s").values) EXPECT_DOUBLE_EQ(v, 1.0);
  for (double v : array(d.cell_data, "S_active").values) EXPECT_EQ(v, 0.0);
  state.displacement = Eigen::Matrix3Xd::Zero(3, p.mesh.num_nodes() - 1);
  try {
    fe::solution_fields(assembler, state);
    FAIL() << "a displacement with a missing node was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("columns for"), std::string::npos) << e.what();
  }
}
