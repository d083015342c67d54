#include "model.hpp"

#include <stdexcept>

#include <pinocchio/parsers/mjcf.hpp>

namespace etsc {

void build_model_from_mjcf(const std::string &path, pinocchio::Model &model) {
  pinocchio::mjcf::buildModel(path, model);
}

static pinocchio::FrameIndex frame_id(const pinocchio::Model &model, const std::string &name) {
  if (!model.existFrame(name)) {
    throw std::invalid_argument("the model has no frame named '" + name + "'");
  }
  return model.getFrameId(name);
}

RobotModel make_robot(const std::string &mjcf, const std::array<std::string, 2> &foot_frames,
                      const std::array<std::string, 2> &hand_frames, const Corners &corners,
                      const std::vector<int> &posture) {
  pinocchio::Model model;
  build_model_from_mjcf(mjcf, model);
  return make_robot(std::move(model), foot_frames, hand_frames, corners, posture);
}

RobotModel make_robot(pinocchio::Model model_in, const std::array<std::string, 2> &foot_frames,
                      const std::array<std::string, 2> &hand_frames, const Corners &corners,
                      const std::vector<int> &posture) {
  RobotModel robot;
  robot.model = std::move(model_in);
  const pinocchio::Model &model = robot.model;
  // A free-flyer root (joint 1, nq 7, nv 6) and 1-DoF joints after it: the ξ-coordinates and
  // the task Jacobians assume that layout.
  if (model.njoints < 2 || model.joints[1].nq() != 7 || model.joints[1].nv() != 6 ||
      model.joints[1].idx_q() != 0 || model.nq != model.nv + 1 || model.nv - 6 <= M_TASK) {
    throw std::invalid_argument(
        "the model needs a free-flyer root (joint 1) and more than 18 1-DoF joints");
  }
  for (int j = 2; j < model.njoints; ++j) {
    if (model.joints[j].nq() != 1 || model.joints[j].nv() != 1) {
      throw std::invalid_argument("joint '" + model.names[j] +
                                  "' is not a 1-DoF joint (nq = nv = 1)");
    }
  }
  for (int k = 0; k < 2; ++k) {
    robot.feet[k] = frame_id(model, foot_frames[k]);
    robot.hands[k] = frame_id(model, hand_frames[k]);
  }
  robot.corners = corners;
  if (static_cast<int>(posture.size()) != robot.r()) {
    throw std::invalid_argument("posture needs n - m = " + std::to_string(robot.r()) +
                                " joint indices");
  }
  for (int p : posture) {
    if (p < 0 || p >= robot.n()) {
      throw std::invalid_argument("posture joint index out of range: " + std::to_string(p));
    }
  }
  robot.posture = posture;
  double m = 0.0;
  for (const auto &inertia : model.inertias) m += inertia.mass();
  robot.total_mass = m;
  return robot;
}

}  // namespace etsc
