// pinocchio's Model from its text archive, in its own translation unit (pinocchio's
// serialization instantiates boost archives for every joint type: slow to compile).
#include <sstream>
#include <stdexcept>

#include <pinocchio/serialization.hpp>

#include "model.hpp"

namespace etsc {

void build_model_from_text(const std::string &text, pinocchio::Model &model) {
  if (text.rfind("22 serialization::archive ", 0) != 0) {  // boost's text archive signature
    throw std::invalid_argument(
        "model must be pinocchio's text archive of a Model (model.saveToString())");
  }
  try {
    model.loadFromString(text);
  } catch (const std::exception &e) {
    throw std::invalid_argument(std::string("model is not a readable pinocchio Model archive (") +
                                e.what() + ")");
  }
}

}  // namespace etsc
