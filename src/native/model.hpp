// The robot model of the compiled tick: pinocchio's Model (built from the paper robot's MJCF, or
// the Python side's model of a described robot, passed serialized) and the facts about it the
// controllers need (task frames, sole corners, posture joints, total mass).
#pragma once

#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody.hpp>

namespace etsc {

// A factorization failed (np.linalg.LinAlgError in Python, the caller's "diverged" path).
struct LinAlgError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using Corners = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>;

constexpr int M_TASK = 18;      // x_T: left foot 6, right foot 6, left hand 3, right hand 3
constexpr int N_TASK_ROWS = 24; // CoM 3, base orientation 3, x_T 18

struct RobotModel {
  pinocchio::Model model;
  std::array<pinocchio::FrameIndex, 2> feet{};
  std::array<pinocchio::FrameIndex, 2> hands{};
  Corners corners = Corners::Zero();  // sole corners in the foot frame [m]
  std::vector<int> posture;           // 0-based joint indices spanning V̂ (6)
  double total_mass = 0.0;            // m̄ [kg], sum of the link masses
  int nv() const { return model.nv; }
  int n() const { return model.nv - 6; }
  int r() const { return n() - M_TASK; }
};

// pinocchio::mjcf::buildModel of the file (its own translation unit: the parser is heavy).
void build_model_from_mjcf(const std::string &path, pinocchio::Model &model);

// The Model of pinocchio's text archive (Model::saveToString, Python's model.saveToString()):
// the same model bit for bit (its own translation unit: the serialization is heavy). Throws
// std::invalid_argument if `text` is not such an archive.
void build_model_from_text(const std::string &text, pinocchio::Model &model);

// The model and its facts; throws std::invalid_argument on unknown frames or bad indices.
RobotModel make_robot(pinocchio::Model model, const std::array<std::string, 2> &foot_frames,
                      const std::array<std::string, 2> &hand_frames, const Corners &corners,
                      const std::vector<int> &posture);
// make_robot of the MJCF file's model (the paper robot).
RobotModel make_robot(const std::string &mjcf, const std::array<std::string, 2> &foot_frames,
                      const std::array<std::string, 2> &hand_frames, const Corners &corners,
                      const std::vector<int> &posture);

}  // namespace etsc
