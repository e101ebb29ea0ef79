#include <algorithm>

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

// Builds from settings already resolved (with_rig_defaults) and prepared (Entry::prepare).
using Maker = std::unique_ptr<Controller> (*)(const ControllerSettings&, std::string*);
// The law's linearisation for the loop check, from the same settings; nullopt: no feedback.
using Linear = std::optional<LinearController> (*)(const ControllerSettings&);
// A damping term's share of the linearisation, added to the inner law's.
using AddLinear = void (*)(const ControllerSettings&, LinearController&);
// The variant's fixed settings, applied over the user's.
using Prepare = void (*)(ControllerSettings&);

std::unique_ptr<Controller> make_afhinf_named(const ControllerSettings& s, std::string_view name,
                                              std::string* error) {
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

// One entry per controller: how it is built and what the loop check needs of it. A damped
// variant (inner != nullptr) is its inner law plus a term: it takes the inner's preparation and
// linearisation and adds its own share.
struct Entry {
  const char* name;
  const char* inner;     // damped variants: the inner law's entry
  Prepare prepare;       // base laws: the variant's fixed settings (nullptr: none)
  Maker make;            // from resolved, prepared settings
  Linear linear;         // base laws: nullptr = no feedback
  AddLinear add_linear;  // damped variants: nullptr = the inner's alone
  bool sampled_design;   // base laws: gains from design_sampled() when design = sampled
  bool needs_lateral;    // acts on the rotor's lateral motion
  bool needs_stator;     // uses theta or theta-dot (the stator encoder)
};

std::optional<LinearController> no_feedback(const ControllerSettings&) {
  return std::nullopt;
}

std::optional<LinearController> pid_linear_of(const ControllerSettings& s) {
  return pid_linear(s);
}

std::optional<LinearController> softspeed_linear(const ControllerSettings& s) {
  return pid_linear(softspeed_pid_settings(s));
}

// Twist damping u_t = -c (e_alpha_dot - e_theta_dot) (the references' speeds are equal).
void add_twist_damping(const ControllerSettings& s, LinearController& c) {
  c.d(0, 2) += s.torsion_gain_nms;
  c.d(0, 3) -= s.torsion_gain_nms;
}

void prepare_proof(ControllerSettings& c) {
  c.law = LawVariant::proof;
}

// As printed: literal u_h sign, sgn() switching, no parameter bound, the paper's gains.
void prepare_literal(ControllerSettings& c) {
  c.law = LawVariant::literal;
  c.design = Design::paper;
  c.theta_bound = ThetaBound::none;
  c.boundary_layer = 0.0;
}

// The smallest change that makes the law track (docs/control.md): Theta_g starts at the
// nominal input gain of the actuated channel (0, 0, 0, g4) instead of a small value everywhere.
void prepare_nominal(ControllerSettings& c) {
  c.law = LawVariant::proof;
  c.theta_g_init = {0.0, 0.0, 0.0, nominal_g4(c)};
}

template <const char* kName>
std::unique_ptr<Controller> make_afhinf(const ControllerSettings& s, std::string* err) {
  return make_afhinf_named(s, kName, err);
}
constexpr char kAfhinf[] = "afhinf";
constexpr char kAfhinfLiteral[] = "afhinf-literal";
constexpr char kAfhinfNominal[] = "afhinf-nominal";

// To add a controller: one entry here (and its class).
const Entry kRegistry[] = {
    {"none", nullptr, nullptr,
     [](const ControllerSettings& s, std::string*) -> std::unique_ptr<Controller> {
       return std::make_unique<detail::OpenLoop>(s);
     },
     no_feedback, nullptr, false, false, false},
    {"pid", nullptr, nullptr,
     [](const ControllerSettings& s, std::string*) -> std::unique_ptr<Controller> {
       return std::make_unique<detail::Pid>(s);
     },
     pid_linear_of, nullptr, false, false, false},
    {kAfhinf, nullptr, prepare_proof, make_afhinf<kAfhinf>, afhinf_linear, nullptr, true, false,
     true},
    {kAfhinfLiteral, nullptr, prepare_literal, make_afhinf<kAfhinfLiteral>, afhinf_linear, nullptr,
     true, false, true},
    {kAfhinfNominal, nullptr, prepare_nominal, make_afhinf<kAfhinfNominal>, afhinf_linear, nullptr,
     true, false, true},
    // Whirl damping acts on the lateral states, outside the torsion model of the check: the
    // check is the inner law's (docs/control.md).
    {"afhinf-whirl", "afhinf", nullptr,
     [](const ControllerSettings& s, std::string* err) {
       return make_whirl_controller("afhinf", s, err);
     },
     nullptr, nullptr, false, true, true},
    {"afhinf-nominal-whirl", "afhinf-nominal", nullptr,
     [](const ControllerSettings& s, std::string* err) {
       return make_whirl_controller("afhinf-nominal", s, err);
     },
     nullptr, nullptr, false, true, true},
    {"pid-whirl", "pid", nullptr,
     [](const ControllerSettings& s, std::string* err) {
       return make_whirl_controller("pid", s, err);
     },
     nullptr, nullptr, false, true, true},
    // Stick-slip (docs/stick-slip.md): the industry anchor and the bit-end damping.
    {"pid-softspeed", nullptr, nullptr,
     [](const ControllerSettings& s, std::string* err) {
       return make_softspeed_controller(s, err);
     },
     softspeed_linear, nullptr, false, false, false},
    {"afhinf-nominal-torsion", "afhinf-nominal", nullptr,
     [](const ControllerSettings& s, std::string* err) {
       return make_torsion_controller("afhinf-nominal", s, err);
     },
     nullptr, add_twist_damping, false, false, true},
};

const Entry* find_entry(std::string_view name) {
  for (const auto& e : kRegistry) {
    if (name == e.name) return &e;
  }
  return nullptr;
}

// The base law under any damping terms.
const Entry* base_of(const Entry* e) {
  while (e != nullptr && e->inner != nullptr) e = find_entry(e->inner);
  return e;
}

}  // namespace

std::optional<ControllerTraits> controller_traits(std::string_view name) {
  const Entry* e = find_entry(name);
  if (e == nullptr) return std::nullopt;
  const Entry* base = base_of(e);
  ControllerTraits t;
  t.feedback = base->linear != no_feedback;
  t.sampled_design = base->sampled_design;
  for (const Entry* x = e; x != nullptr; x = x->inner ? find_entry(x->inner) : nullptr) {
    t.needs_lateral = t.needs_lateral || x->needs_lateral;
    t.needs_stator = t.needs_stator || x->needs_stator;
  }
  return t;
}

ControllerSettings prepared_settings(std::string_view name, const ControllerSettings& s) {
  ControllerSettings c = with_rig_defaults(s);
  const Entry* base = base_of(find_entry(name));
  if (base != nullptr && base->prepare != nullptr) base->prepare(c);
  return c;
}

std::optional<LinearController> linearise(std::string_view name, const ControllerSettings& s) {
  const Entry* e = find_entry(name);
  if (e == nullptr) return std::nullopt;
  if (e->inner != nullptr) {
    auto c = linearise(e->inner, s);
    if (c && e->add_linear != nullptr) e->add_linear(with_rig_defaults(s), *c);
    return c;
  }
  return e->linear(prepared_settings(name, s));
}

std::vector<std::string> controller_names() {
  std::vector<std::string> out;
  for (const auto& e : kRegistry) out.emplace_back(e.name);
  return out;
}

std::unique_ptr<Controller> make_controller(std::string_view name, const ControllerSettings& s,
                                            std::string* error) {
  const Entry* e = find_entry(name);
  if (e == nullptr) {
    if (error) {
      std::string names;
      for (const auto& x : kRegistry) names += std::string(names.empty() ? "" : "|") + x.name;
      *error = "unknown controller '" + std::string(name) + "' (expected " + names + ")";
    }
    return nullptr;
  }
  if (auto err = validate(name, s)) {
    if (error) *error = *err;
    return nullptr;
  }
  ControllerSettings c = with_rig_defaults(s);
  if (e->prepare != nullptr) e->prepare(c);
  return e->make(c, error);
}

}  // namespace rigdrive::control
