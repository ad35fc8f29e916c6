#pragma once
// Files of the elbow model for `prestretch arm mesh`: what a person opens in ParaView or Gmsh,
// and the paper-Table-1-style element count.
//
//   arm_muscles.vtu   the muscle tets (reference pose) with cell data region, part (0 tendon
//                     proximal ... 4 tendon distal), muscle (0 anconeus ... 4 triceps), fibre
//   arm_bones.vtp     the bone capsules triangulated (cell data bone: 0 humerus, 1 forearm)
//   arm.msh           Gmsh 4.1 ASCII: one volume physical group per region, one surface group
//                     per node set (origin/insertion/surface faces, humerus, forearm); read_arm
//                     reads it back
//   tet_counts.txt    the count table as text; tet_counts.json the same as JSON
//   arm_model.json    hinge point and axis, Θ_ini, forearm mass and centre of mass, bone
//                     capsules, muscles, and the forearm node indices (for post-processing)
#include <Eigen/Dense>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fe_backend/arm/arm_model.hpp"

namespace prestretch::arm {

// Writes the files above into `dir` (created if needed), each atomically.
void write_arm_files(const ArmModel& model, const std::filesystem::path& dir);

// Per muscle: tets, nodes, and the tets of its tendons, transition zones and belly; a total row.
std::string tet_count_table(const ArmModel& model);
nlohmann::json tet_count_json(const ArmModel& model);

// The non-mesh data of the model (arm_model.json).
nlohmann::json model_json(const ArmModel& model);

// The mesh as Gmsh 4.1 ASCII (text of arm.msh): regions as volume physical groups; face sets
// as surface physical groups (a triangle shared by several sets is written once, in an entity
// carrying all their tags); node sets without a face set of the same name as point groups.
std::string gmsh_text(const fe::Mesh& mesh);

// A closed triangulated capsule surface (outward triangles).
struct SurfaceMesh {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<int, 3>> triangles;
};
SurfaceMesh capsule_surface(const Capsule& capsule, int around = 24, int per_cap = 6);

// The bones as VTK XML PolyData with the forearm turned by `theta_rad` about the hinge from the
// reference pose (θ of the FE hinge; 0 = the reference pose Θ_ini). Cell data: bone (0 humerus,
// 1 forearm) and capsule (index in humerus then forearm order).
void write_bones_vtp(const std::filesystem::path& path, const ArmModel& model, double theta_rad = 0.0);

}  // namespace prestretch::arm
