#include "controllers.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/sampled.hpp"
#include "rigdrive/control/torsion.hpp"
#include "rigdrive/control/whirl.hpp"

namespace rigdrive::control {

const char* fault_name(Fault f) noexcept {
  switch (f) {
    case Fault::none:
      return "none";
    case Fault::non_finite_input:
      return "non_finite_input";
    case Fault::non_finite_internal:
      return "non_finite_internal";
  }
  return "unknown";
}

namespace {

using Maker = std::unique_ptr<Controller> (*)(const ControllerSettings&, std::string*);

std::unique_ptr<Controller> make_afhinf_named(ControllerSettings s, std::string_view name,
                                              std::string* error) {
  if (auto err = validate(s)) {
    if (error) *error = *err;
    return nullptr;
  }
  const PResult p = design_p(s);
  SampledDesign sampled;
  if (s.design == Design::sampled) {
    sampled = design_sampled(s);
    if (sampled.error) {
      if (error) *error = *sampled.error;
      return nullptr;
    }
  }
  return std::make_unique<detail::AfHinf>(s, p.p, sampled, std::string(name));
}

struct Entry {
  const char* name;
  Maker make;
};

// To add a controller: one line here (and its class in controllers.hpp/.cpp).
const Entry kRegistry[] = {
    {"none",
     [](const ControllerSettings& s, std::string*) -> std::unique_ptr<Controller> {
       return std::make_unique<detail::OpenLoop>(s);
     }},
    {"pid",
     [](const ControllerSettings& s, std::string*) -> std::unique_ptr<Controller> {
       return std::make_unique<detail::Pid>(s);
     }},
    {"afhinf",
     [](const ControllerSettings& s, std::string* err) {
       ControllerSettings c = s;
       c.law = LawVariant::proof;
       return make_afhinf_named(c, "afhinf", err);
     }},
    {"afhinf-literal",
     [](const ControllerSettings& s, std::string* err) {
       // As printed: literal u_h sign, sgn() switching, no parameter bound.
       ControllerSettings c = s;
       c.law = LawVariant::literal;
       c.design = Design::paper;
       c.theta_bound = ThetaBound::none;
       c.boundary_layer = 0.0;
       return make_afhinf_named(c, "afhinf-literal", err);
     }},
    {"afhinf-nominal",
     [](const ControllerSettings& s, std::string* err) {
       // The smallest change that makes the law track (docs/control.md): Theta_g starts at the
       // nominal input gain of the actuated channel (0, 0, 0, g4) instead of 0.01 everywhere.
       ControllerSettings c = s;
       c.law = LawVariant::proof;
       c.theta_g_init = {0.0, 0.0, 0.0, nominal_g4(s)};
       return make_afhinf_named(c, "afhinf-nominal", err);
     }},
    {"afhinf-whirl", [](const ControllerSettings& s,
                        std::string* err) { return make_whirl_controller("afhinf", s, err); }},
    {"afhinf-nominal-whirl",
     [](const ControllerSettings& s, std::string* err) {
       return make_whirl_controller("afhinf-nominal", s, err);
     }},
    {"pid-whirl", [](const ControllerSettings& s,
                     std::string* err) { return make_whirl_controller("pid", s, err); }},
    // Stick-slip (docs/stick-slip.md): the industry anchor and the bit-end damping.
    {"pid-softspeed", [](const ControllerSettings& s,
                         std::string* err) { return make_softspeed_controller(s, err); }},
    {"afhinf-nominal-torsion",
     [](const ControllerSettings& s, std::string* err) {
       return make_torsion_controller("afhinf-nominal", s, err);
     }},
};

}  // namespace

std::vector<std::string> controller_names() {
  std::vector<std::string> out;
  for (const auto& e : kRegistry) out.emplace_back(e.name);
  return out;
}

std::unique_ptr<Controller> make_controller(std::string_view name, const ControllerSettings& s,
                                            std::string* error) {
  for (const auto& e : kRegistry) {
    if (name != e.name) continue;
    if (auto err = validate(name, s)) {
      if (error) *error = *err;
      return nullptr;
    }
    return e.make(s, error);
  }
  if (error) {
    std::string names;
    for (const auto& e : kRegistry) names += std::string(names.empty() ? "" : "|") + e.name;
    *error = "unknown controller '" + std::string(name) + "' (expected " + names + ")";
  }
  return nullptr;
}

}  // namespace rigdrive::control
