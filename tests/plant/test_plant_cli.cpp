// rigdrive-sim offline: argument errors give a message naming the problem, usage, exit 2;
// a good run prints every metric and writes the CSV with the exact header; parameters by name.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "rigdrive/common/progress.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rp = rigdrive::plant;

namespace {
struct Outcome {
  int code;
  std::string out;
  std::string err;
};
Outcome offline(std::vector<std::string> args) {
  std::ostringstream out;
  std::ostringstream err;
  const int code = rp::app::offline_command(args, out, err);
  return {code, out.str(), err.str()};
}
std::string temp_path(const char* name) {
  return (::testing::TempDir() + "/") + name;
}
}  // namespace

TEST(PlantCli, BadArgumentsExitTwoWithMessageAndUsage) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--bogus"}, "--bogus"},
      {{"--duration"}, "--duration"},
      {{"--duration", "abc"}, "--duration"},
      {{"--duration", "-1"}, "--duration"},
      {{"--duration", "nan"}, "--duration"},
      {{"--torque", "1e-2x"}, "--torque"},
      {{"--dt-control", "0"}, "--dt-control"},
      {{"--duration", "0.001", "--dt-control", "0.01"}, "--dt-control"},
      {{"--set", "K_q=1"}, "K_q"},
      {{"--set", "K_p"}, "NAME=VALUE"},
      {{"--set", "m=-1"}, "m"},
      {{"--set", "D=0.1"}, "D"},
      {{"--set", "mu=abc"}, "mu"},
      {{"--x0", "1,2,3"}, "8"},
      {{"--x0", "0.01,0,0,0,0,0,0,0,0"}, "8"},
      {{"--x0", "0,0,0,0,0,0,0,0"}, "rho"},
      {{"--x0", "0.01,0,0,x,0,0,0,0"}, "--x0"},
      {{"--skip-probability", "1"}, "--skip-probability"},
      {{"--skip-probability", "-0.1"}, "--skip-probability"},
      {{"--skip-probability", "abc"}, "--skip-probability"},
      {{"--skip-seed", "-1"}, "--skip-seed"},
      {{"--skip-seed", "1x"}, "--skip-seed"},
  };
  for (const auto& [args, needle] : cases) {
    const Outcome o = offline(args);
    EXPECT_EQ(o.code, 2) << args.front();
    EXPECT_NE(o.err.find(needle), std::string::npos) << o.err;
    EXPECT_NE(o.err.find("usage:"), std::string::npos) << o.err;
  }
}

// A loop that skips periods: deterministic per seed, counted, and absent when not asked for.
TEST(PlantCli, SkippedPeriodsRepeatPerSeedAndAreCounted) {
  const std::vector<std::string> base = {
      "--duration",   "1",   "--dt-control",     "0.02",
      "--controller", "pid", "--controller-set", "period_s=0.02"};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = base;
    a.insert(a.end(), extra.begin(), extra.end());
    return offline(a);
  };
  const Outcome plain = offline(base);
  const Outcome zero = with({"--skip-probability", "0"});
  const Outcome s1 = with({"--skip-probability", "0.3", "--skip-seed", "7"});
  const Outcome s1_again = with({"--skip-probability", "0.3", "--skip-seed", "7"});
  const Outcome s2 = with({"--skip-probability", "0.3", "--skip-seed", "8"});
  for (const Outcome* o : {&plain, &zero, &s1, &s1_again, &s2}) ASSERT_EQ(o->code, 0) << o->err;
  auto sim_only = [](std::string text) {  // all but the wall-clock line
    const auto at = text.find("wall_seconds ");
    if (at != std::string::npos) text.erase(at, text.find('\n', at) - at + 1);
    return text;
  };
  EXPECT_EQ(sim_only(zero.out), sim_only(plain.out));
  EXPECT_EQ(plain.out.find("skipped_periods"), std::string::npos);
  EXPECT_EQ(sim_only(s1.out), sim_only(s1_again.out));
  EXPECT_NE(sim_only(s1.out), sim_only(s2.out));
  const auto pos = s1.out.find("skipped_periods ");
  ASSERT_NE(pos, std::string::npos) << s1.out;
  const long skipped = std::stol(s1.out.substr(pos + 16));
  // 50 periods, the first always run: about 0.3 * 49 skipped.
  EXPECT_GT(skipped, 5);
  EXPECT_LT(skipped, 25);
}

TEST(PlantCli, UnknownParameterListsValidNames) {
  rp::Params p;
  const auto err = rp::set_param(p, "Kp", 1.0);
  ASSERT_TRUE(err.has_value());
  for (auto n : rp::param_names()) EXPECT_NE(err->find(std::string(n)), std::string::npos) << n;
}

TEST(PlantCli, SetParamChangesOnlyValidValues) {
  rp::Params p;
  EXPECT_FALSE(rp::set_param(p, "K_p", 1e5).has_value());
  EXPECT_EQ(p.K_p_n_per_m, 1e5);
  EXPECT_FALSE(rp::set_param_assignment(p, "e=0.01").has_value());
  EXPECT_EQ(p.e_m, 0.01);
  EXPECT_FALSE(rp::set_param(p, "damping", 0.2).has_value());
  EXPECT_EQ(p.damping_r_ns_per_m, 0.2);
  EXPECT_EQ(p.damping_tor_nms_per_rad, 0.2);
  EXPECT_TRUE(rp::set_param(p, "d", 0.5).has_value());  // d >= D rejected, p unchanged
  EXPECT_EQ(p.d_m, 0.152);
  for (auto n : rp::param_names()) {
    if (n == "damping") continue;
    EXPECT_TRUE(rp::get_param(p, n).has_value()) << n;
  }
}

TEST(PlantCli, RunPrintsMetricsAndWritesCsvAndJson) {
  const std::string csv = temp_path("plant_cli_run.csv");
  const std::string json = temp_path("plant_cli_run.json");
  const Outcome o = offline({"--duration", "0.05", "--dt-control=0.001", "--csv", csv,
                             "--metrics-json", json, "--set", "mu=0.2"});
  ASSERT_EQ(o.code, 0) << o.err;
  for (const char* m : {"rms_radial_dev_m", "rms_rho_m", "max_rho_m", "contact_fraction", "impacts",
                        "energy_balance_rel", "sim_seconds", "wall_seconds"}) {
    EXPECT_NE(o.out.find(m), std::string::npos) << m;
  }
  std::ifstream in(csv);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(
      header,
      "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,contact,F_normal,F_t,T_bit");
  EXPECT_EQ(header, std::string(rp::csv_header()));
  int rows = 0;
  std::string line;
  while (std::getline(in, line)) {
    ++rows;
    int commas = 0;
    for (char c : line) commas += c == ',';
    EXPECT_EQ(commas, 13) << line;
  }
  EXPECT_EQ(rows, 50);  // one per control period
  std::ifstream jin(json);
  std::stringstream js;
  js << jin.rdbuf();
  EXPECT_NE(js.str().find("\"energy_balance_rel\""), std::string::npos);
  std::remove(csv.c_str());
  std::remove(json.c_str());
}

TEST(PlantCli, UnwritableOutputIsAnError) {
  const Outcome o = offline({"--duration", "0.01", "--csv", "/nonexistent-dir/x.csv"});
  EXPECT_EQ(o.code, 2);
  EXPECT_NE(o.err.find("/nonexistent-dir/x.csv"), std::string::npos);
}

TEST(PlantCli, SingularRunFailsWithExitOne) {
  // Only the polar model (lateral_polar=1) is singular on the axis.
  const Outcome o = offline({"--duration", "1", "--torque", "0", "--set", "lateral_polar=1"});
  EXPECT_EQ(o.code, 1);
  EXPECT_NE(o.err.find("singular"), std::string::npos) << o.err;
}

TEST(PlantCli, TheIssueCaseRunsThroughTheAxisByDefault) {
  // Issue 14: from rest with no torque the polar model stopped at t = 0.26 s.
  const Outcome o = offline({"--duration", "1", "--torque", "0"});
  EXPECT_EQ(o.code, 0) << o.err;
  EXPECT_NE(o.out.find("sim_seconds 1\n"), std::string::npos) << o.out;
}

TEST(PlantCli, SetAtStepsTheWeightOnBitAndRefusesBadInput) {
  const Outcome ok = offline({"--duration", "3", "--torque", "0.045", "--set-at", "1:bit_wob_n=5"});
  EXPECT_EQ(ok.code, 0) << ok.err;
  const Outcome off = offline({"--duration", "3", "--torque", "0.045"});
  EXPECT_NE(ok.out, off.out) << "the step must change the run";
  for (const char* bad : {"1:nope=5", "abc:bit_wob_n=5", "1:bit_wob_n=-1", "1:lateral_polar=1"}) {
    const Outcome o = offline({"--duration", "0.01", "--set-at", bad});
    EXPECT_EQ(o.code, 2) << bad;
    EXPECT_NE(o.err.find("--set-at"), std::string::npos) << o.err;
  }
}

// The CSV's T_bit is the bit torque the model applies: zero before the step (no bit), the issue's
// slip law (written here, not taken from bit_rock.cpp) after it, never above the static torque.
TEST(PlantCli, CsvBitTorqueColumnFollowsTheWobStep) {
  const std::string csv = temp_path("plant_cli_bit.csv");
  const Outcome o =
      offline({"--duration", "2", "--torque", "0.045", "--set-at", "1:bit_wob_n=5", "--csv", csv});
  ASSERT_EQ(o.code, 0) << o.err;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  int before = 0, slipping = 0, stuck = 0;
  const double w_r = 5 * 0.01;  // W * R_b with the default radius and friction
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 14u) << line;
    const double t = v[0], theta_dot = v[6], t_bit = v[13];
    if (t < 1.0 - 1e-9) {
      EXPECT_EQ(t_bit, 0.0) << "t=" << t;
      ++before;
    } else if (std::abs(theta_dot) > 0.05) {
      const double mu = 0.5 + 0.3 * std::exp(-0.9 * std::abs(theta_dot));
      EXPECT_NEAR(t_bit, std::copysign(w_r * mu, theta_dot), 1e-12) << "t=" << t;
      ++slipping;
    } else {
      EXPECT_LE(std::abs(t_bit), w_r * 0.8 + 1e-12) << "t=" << t;
      ++stuck;
    }
  }
  EXPECT_EQ(before, 1000);
  EXPECT_GT(slipping + stuck, 900);
  std::remove(csv.c_str());
}

TEST(PlantCli, ModelFlagsAcceptOnlyZeroOrOne) {
  const Outcome o = offline({"--duration", "0.01", "--set", "lateral_polar=2"});
  EXPECT_EQ(o.code, 2);
  EXPECT_NE(o.err.find("lateral_polar"), std::string::npos) << o.err;
}

// The progress bar of long offline runs: its text, and nothing at all when not on a terminal.
TEST(OfflineProgress, TextShowsFractionElapsedAndWhatIsLeft) {
  using rigdrive::common::progress_text;
  EXPECT_EQ(progress_text("run", 0.5, 2.0, 10), "run [#####-----]  50%  2.0 s, ~2.0 s left");
  EXPECT_EQ(progress_text("run", 0.25, 1.0, 4), "run [#---]  25%  1.0 s, ~3.0 s left");
  EXPECT_EQ(progress_text("run", 1.7, 3.0, 4), "run [####] 100%  3.0 s");
  EXPECT_EQ(progress_text("run", -1.0, 0.0, 4), "run [----]   0%  0.0 s");
  EXPECT_EQ(progress_text("run", std::nan(""), 0.0, 4), "run [----]   0%  0.0 s");
}

TEST(OfflineProgress, NoBarWhenStderrIsNotATerminal) {
  // ctest's stderr is a pipe or file: a whole run writes nothing but the metrics to stdout.
  std::FILE* tmp = std::tmpfile();
  ASSERT_NE(tmp, nullptr);
  const int saved = ::dup(STDERR_FILENO);
  ::dup2(::fileno(tmp), STDERR_FILENO);
  std::ostringstream out, err;
  const std::vector<std::string> args{"--duration", "2"};
  const int rc = rp::app::offline_command(args, out, err);
  std::fflush(stderr);
  ::dup2(saved, STDERR_FILENO);
  ::close(saved);
  EXPECT_EQ(rc, 0) << err.str();
  EXPECT_EQ(std::ftell(tmp), 0L) << "something was drawn on a non-terminal stderr";
  std::fclose(tmp);
}

// --scenario: the shipped stick-slip file runs, its per-controller settings apply only to that
// controller and the command line overrides them; bad files exit 2 naming the problem.
namespace {
std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}
}  // namespace

TEST(PlantCli, ScenarioFileWithPerControllerSettings) {
  const std::string file = std::string(RIGDRIVE_SCENARIO_DIR) + "/stick-slip.json";
  const Outcome from_file = offline({"--scenario", file, "--controller", "pid", "--duration", "3"});
  ASSERT_EQ(from_file.code, 0) << from_file.err;
  EXPECT_NE(from_file.out.find("stick_slip_severity"), std::string::npos);
  EXPECT_NE(from_file.out.find("stuck_fraction"), std::string::npos);
  EXPECT_NE(from_file.out.find("bit_speed_peak_ratio"), std::string::npos);
  // The file's pid settings, given explicitly on top, change nothing...
  const Outcome explicit_sets =
      offline({"--scenario", file, "--controller", "pid", "--duration", "3", "--controller-set",
               "pid_kp=1", "--controller-set", "pid_ki=5"});
  ASSERT_EQ(explicit_sets.code, 0) << explicit_sets.err;
  const auto strip_wall = [](const std::string& s) {
    std::string out;
    std::istringstream in(s);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("wall_seconds", 0) != 0) out += line + "\n";
    }
    return out;
  };
  EXPECT_EQ(strip_wall(from_file.out), strip_wall(explicit_sets.out));
  // ...and the default pid settings on the command line override them.
  const Outcome soft =
      offline({"--scenario", file, "--controller", "pid", "--duration", "3", "--controller-set",
               "pid_kp=0.05", "--controller-set", "pid_ki=0.2"});
  ASSERT_EQ(soft.code, 0) << soft.err;
  EXPECT_NE(strip_wall(from_file.out), strip_wall(soft.out));
}

TEST(PlantCli, BadScenarioFilesExitTwoNamingTheProblem) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"{\"nope\": 1}", "nope"},
      {"{\"params\": {\"bit_wob_n\": -1}}", "bit_wob_n"},
      {"{\"params\": {\"bogus\": 1}}", "bogus"},
      {"{\"x0\": [1, 2]}", "x0"},
      {"{\"set_at\": [\"x:bit_wob_n=1\"]}", "set_at"},
      {"{\"controllers\": {\"nosuch\": {}}}", "nosuch"},
      {"{\"controllers\": {\"pid\": {\"pid_nope\": 1}}}", "pid_nope"},
      {"{\"duration_s\": \"long\"}", "duration_s"},
      {"{ not json", "--scenario"},
  };
  int i = 0;
  for (const auto& [text, culprit] : cases) {
    const std::string path = write_temp("scenario_bad_" + std::to_string(i++) + ".json", text);
    const Outcome o = offline({"--scenario", path, "--duration", "0.01"});
    EXPECT_EQ(o.code, 2) << text;
    EXPECT_NE(o.err.find(culprit), std::string::npos) << text << "\n" << o.err;
  }
  const Outcome missing = offline({"--scenario", "/nonexistent/s.json"});
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("/nonexistent/s.json"), std::string::npos);
}
