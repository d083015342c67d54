#include "model.hpp"

#include <stdexcept>

#include <pinocchio/parsers/mjcf.hpp>

namespace etsc {

void build_model_from_mjcf(const std::string &path, pinocchio::Model &model) {
  pinocchio::mjcf::buildModel(path, model);
}

static pinocchio::FrameIndex frame_id(const pinocchio::Model &model, const std::string &name) {
  if (!model.existFrame(name)) {
    throw std::invalid_argument("the MJCF model has no frame named '" + name + "'");
  }
  return model.getFrameId(name);
}

RobotModel make_robot(const std::string &mjcf, const std::array<std::string, 2> &foot_frames,
                      const std::array<std::string, 2> &hand_frames, const Corners &corners,
                      const std::vector<int> &posture) {
  RobotModel robot;
  build_model_from_mjcf(mjcf, robot.model);
  const pinocchio::Model &model = robot.model;
  if (model.nq != model.nv + 1 || model.nv - 6 <= M_TASK) {
    throw std::invalid_argument("the MJCF model needs a free-flyer root and more than 18 joints");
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
