// Mesh sequencing in the FE core: a displacement field moved from one mesh of a set of bodies to
// another (fe/transfer.hpp), checked on fields linear in the reference coordinates, which both
// interpolation and extrapolation reproduce exactly; and nodes pushed out of rigid capsules
// (fe/contact.hpp), checked against the capsule's distance function.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/contact.hpp"
#include "fe_backend/fe/problem.hpp"
#include "fe_backend/fe/transfer.hpp"

using namespace prestretch::fe;

namespace {

// Two boxes as separate bodies "left.part" (x in [0, 1]) and "right.part" (x in [2, 3]), each
// split n times along every axis, stretched by `grow` beyond [0, 1] in y and z (grow > 0: the
// box is larger than the unit one, its outer nodes outside a unit-sized source).
Mesh two_bodies(int n, double grow) {
  const Eigen::Vector3d lo(0, -grow, -grow), hi(1, 1 + grow, 1 + grow);
  const Mesh left = box_mesh(lo, hi, n, n, n);
  Mesh out = left;
  out.region_names = {"left.part", "right.part"};
  const int offset = left.num_nodes();
  out.nodes.conservativeResize(3, 2 * offset);
  out.nodes.rightCols(offset) = left.nodes.colwise() + Eigen::Vector3d(2, 0, 0);
  for (const auto& t : left.tets) out.tets.push_back({t[0] + offset, t[1] + offset, t[2] + offset, t[3] + offset});
  out.tet_region.assign(left.tets.size(), 0);
  out.tet_region.resize(out.tets.size(), 1);
  out.node_sets.clear();
  out.face_sets.clear();
  return out;
}

int body(const std::string& region) {
  if (region.rfind("left.", 0) == 0) return 0;
  if (region.rfind("right.", 0) == 0) return 1;
  return -1;
}

// A different linear field on each body: u = A_b X + c_b.
Eigen::Vector3d field(int b, const Eigen::Vector3d& X) {
  Eigen::Matrix3d A;
  if (b == 0) A << 0.10, -0.20, 0.05, 0.30, 0.02, -0.10, -0.04, 0.15, 0.20;
  else A << -0.30, 0.10, 0.00, 0.05, 0.25, 0.10, 0.20, -0.05, -0.15;
  return A * X + (b == 0 ? Eigen::Vector3d(1, -2, 0.5) : Eigen::Vector3d(-0.7, 0.3, 2));
}

Eigen::Matrix3Xd linear_fields(const Mesh& mesh) {
  Eigen::Matrix3Xd u(3, mesh.num_nodes());
  for (int a = 0; a < mesh.num_nodes(); ++a) u.col(a) = field(mesh.nodes(0, a) < 1.5 ? 0 : 1, mesh.nodes.col(a));
  return u;
}

// A 4 × 4 mm slab of `thickness` (y from 0 up) in `layers`, its bottom nodes the candidates of a
// rod along x with radius 2 whose surface reaches y = 0.5 at z = 0.
Problem slab_on_rod(double thickness, int layers) {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(-2, 0, -2), Eigen::Vector3d(2, thickness, 2), 4, layers, 4);
  p.mesh.node_sets["bottom"] = p.mesh.node_set("ymin");
  p.contacts.push_back({"rod", Eigen::Vector3d(-3, -1.5, 0), Eigen::Vector3d(3, -1.5, 0), 2.0, false, "bottom", 100.0});
  return p;
}

}  // namespace

TEST(TransferDisplacement, LinearFieldsOfEachBodyAreTransferredExactly) {
  const Mesh coarse = two_bodies(2, 0.0);
  const Mesh fine = two_bodies(5, 0.08);   // outer layer of nodes 0.08 outside the coarse boxes
  const Eigen::Matrix3Xd u = transfer_displacement(coarse, linear_fields(coarse), fine, body);
  ASSERT_EQ(u.cols(), fine.num_nodes());
  int outside = 0;
  for (int a = 0; a < fine.num_nodes(); ++a) {
    const Eigen::Vector3d X = fine.nodes.col(a);
    if (X[1] < 0 || X[1] > 1 || X[2] < 0 || X[2] > 1) ++outside;
    const Eigen::Vector3d expected = field(X[0] < 1.5 ? 0 : 1, X);
    EXPECT_LT((u.col(a) - expected).norm(), 1e-12) << "node " << a << " at " << X.transpose();
  }
  EXPECT_GT(outside, fine.num_nodes() / 3);   // the extrapolation is exercised
}

TEST(TransferDisplacement, PiecewiseLinearFieldIsInterpolatedAtInteriorNodes) {
  // A field that is not linear: the transfer is the coarse mesh's linear interpolant, so at a
  // fine node it is the barycentric average of the coarse tet's corners, never outside their range.
  const Mesh coarse = two_bodies(2, 0.0);
  const Mesh fine = two_bodies(4, 0.0);
  Eigen::Matrix3Xd u(3, coarse.num_nodes());
  for (int a = 0; a < coarse.num_nodes(); ++a) {
    const Eigen::Vector3d X = coarse.nodes.col(a);
    u.col(a) = Eigen::Vector3d(std::sin(3 * X[0]), X[1] * X[1], X[0] * X[2]);
  }
  const Eigen::Matrix3Xd v = transfer_displacement(coarse, u, fine, body);
  // Nodes the two meshes share (every other fine node per axis) take the coarse value itself.
  int shared = 0;
  for (int a = 0; a < fine.num_nodes(); ++a)
    for (int b = 0; b < coarse.num_nodes(); ++b)
      if ((fine.nodes.col(a) - coarse.nodes.col(b)).norm() < 1e-12) {
        EXPECT_LT((v.col(a) - u.col(b)).norm(), 1e-12);
        ++shared;
      }
  EXPECT_EQ(shared, coarse.num_nodes());
  for (int c = 0; c < 3; ++c) {
    EXPECT_LE(v.row(c).maxCoeff(), u.row(c).maxCoeff() + 1e-12);
    EXPECT_GE(v.row(c).minCoeff(), u.row(c).minCoeff() - 1e-12);
  }
}

TEST(TransferDisplacement, MismatchedInputsAreNamed) {
  const Mesh coarse = two_bodies(1, 0.0);
  const Mesh fine = two_bodies(2, 0.0);
  try {
    transfer_displacement(coarse, Eigen::Matrix3Xd::Zero(3, 3), fine, body);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("3 nodes"), std::string::npos) << e.what();
  }
  Mesh renamed = coarse;   // the source has the right body under another name: no tets of it
  renamed.region_names[1] = "other";
  EXPECT_THROW(transfer_displacement(renamed, linear_fields(renamed), fine, body), std::invalid_argument);
  // Nodes of no body get zero.
  const BodyOfRegion left_only = [](const std::string& r) { return r == "left.part" ? 0 : -1; };
  const Eigen::Matrix3Xd u = transfer_displacement(coarse, linear_fields(coarse), fine, left_only);
  for (int a = 0; a < fine.num_nodes(); ++a)
    if (fine.nodes(0, a) > 1.5) EXPECT_EQ(u.col(a).norm(), 0.0);
}

TEST(PushOutOfCapsules, NodesInsideEndOnTheSurfaceAndOthersStay) {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(4, 4, 4), 4, 4, 4);
  std::vector<int> all(p.mesh.num_nodes());
  for (int a = 0; a < p.mesh.num_nodes(); ++a) all[a] = a;
  p.mesh.node_sets["all"] = all;
  RigidHinge h;
  h.node_set = "xmin";   // carried: never moved
  h.axis_point = Eigen::Vector3d(-3, 1, 2);
  h.axis_direction = Eigen::Vector3d(0.1, 0.2, 1.0);
  p.hinge = h;
  // A fixed capsule along z through the top face and a carried one along x through the bottom.
  p.contacts.push_back({"fixed", Eigen::Vector3d(2, 4.6, -1), Eigen::Vector3d(2, 4.6, 5), 1.0, false, "all", 100.0});
  p.contacts.push_back({"carried", Eigen::Vector3d(-1, -0.5, 2), Eigen::Vector3d(5, -0.5, 2), 0.9, true, "all", 100.0});
  const double theta = 0.02;
  Eigen::Matrix3Xd x = p.mesh.nodes;
  const Penetration before = max_penetration(p, x, theta);
  ASSERT_GT(before.nodes_in_contact, 0);
  const int moved = push_out_of_capsules(p, x, theta);
  EXPECT_GT(moved, 0);
  const auto& carried = p.mesh.node_set("xmin");
  const Eigen::Matrix3d R = rotation(h.axis_direction.normalized(), theta);
  for (int a = 0; a < p.mesh.num_nodes(); ++a) {
    const bool is_carried = std::binary_search(carried.begin(), carried.end(), a);
    if (is_carried) {
      EXPECT_EQ((x.col(a) - p.mesh.nodes.col(a)).norm(), 0.0);
      continue;
    }
    if ((x.col(a) - p.mesh.nodes.col(a)).norm() == 0.0) continue;
    // A moved node lies on the surface of the capsule it was in (the carried one in its frame),
    // moved along the normal: the closest point on the axis is the same before and after.
    double on_surface = 1e300;
    for (const ContactCapsule& cap : p.contacts) {
      auto local = [&](const Eigen::Vector3d& y) {
        return cap.moves_with_hinge ? Eigen::Vector3d(h.axis_point + R.transpose() * (y - h.axis_point)) : y;
      };
      const Eigen::Vector3d y = local(x.col(a)), y0 = local(p.mesh.nodes.col(a));
      const Eigen::Vector3d q = closest_point_on_segment(cap.a, cap.b, y);
      if ((q - closest_point_on_segment(cap.a, cap.b, y0)).norm() < 1e-9)
        on_surface = std::min(on_surface, std::abs((y - q).norm() - cap.radius));
    }
    EXPECT_LT(on_surface, 1e-9) << "node " << a;
  }
  // The box's outer layer of tets is 1 mm thick, deeper than both penetrations: every node that
  // was inside is out now, except the carried ones.
  const Penetration after = max_penetration(p, x, theta);
  for (int a = 0; a < p.mesh.num_nodes(); ++a) {
    if (std::binary_search(carried.begin(), carried.end(), a)) continue;
    for (const ContactCapsule& cap : p.contacts) {
      const Eigen::Vector3d y = cap.moves_with_hinge ? Eigen::Vector3d(h.axis_point + R.transpose() * (x.col(a) - h.axis_point))
                                                     : Eigen::Vector3d(x.col(a));
      EXPECT_GE((y - closest_point_on_segment(cap.a, cap.b, y)).norm(), cap.radius - 1e-9) << cap.name << " node " << a;
    }
  }
  EXPECT_LT(after.nodes_in_contact, before.nodes_in_contact);
}

TEST(PushOutOfCapsules, AMoveThatWouldInvertATetIsShortened) {
  // A thin slab (0.2 mm) whose bottom nodes sit 0.5 mm deep in a capsule: moving them the whole
  // way would turn the slab inside out, so they move only part of it and every tet stays valid.
  const Problem p = slab_on_rod(0.2, 1);
  Eigen::Matrix3Xd x = p.mesh.nodes;
  ASSERT_NEAR(max_penetration(p, x, 0.0).depth, 0.5, 1e-12);
  push_out_of_capsules(p, x, 0.0);
  for (const auto& t : p.mesh.tets) {
    Eigen::Matrix3d now;
    for (int k = 0; k < 3; ++k) now.col(k) = x.col(t[k + 1]) - x.col(t[0]);
    EXPECT_GE(now.determinant() / 6.0, 0.2 * tet_volume(p.mesh.nodes, t) - 1e-12);
  }
  EXPECT_LT(max_penetration(p, x, 0.0).depth, 0.5);
}

TEST(PushOutOfCapsules, ShallowPenetrationsStay) {
  // keep_depth: nodes deeper than it end at that depth, shallower ones stay where they are.
  const Problem p = slab_on_rod(2.0, 2);
  Eigen::Matrix3Xd x = p.mesh.nodes;
  // Bottom nodes at z = 0 are 0.5 deep, at |z| = 1 about 0.197 deep.
  EXPECT_EQ(push_out_of_capsules(p, x, 0.0, 0.3), 5);   // the five nodes along z = 0
  for (int a : p.mesh.node_set("bottom")) {
    const Eigen::Vector3d X = p.mesh.nodes.col(a);
    const double depth0 = 2.0 - (X - Eigen::Vector3d(X[0], -1.5, 0)).norm();
    const double depth = 2.0 - (x.col(a) - Eigen::Vector3d(x(0, a), -1.5, 0)).norm();
    if (depth0 > 0.3) EXPECT_NEAR(depth, 0.3, 1e-12) << a;
    else EXPECT_EQ((x.col(a) - X).norm(), 0.0) << a;
  }
}
