// The fixture of the end-to-end tests that run rigdrived itself: start it on a config, talk to its
// JSON status socket, wait until its status says something, stop it. Used by the e2e, persistence,
// fault-injection and interop tests (and bus_run.hpp).
//
// Call order:
//   const std::string dir = make_temp_dir("rigdrive-x");          // $TMPDIR/rigdrive-x-XXXXXX
//   Rigdrived d(RIGDRIVED_BIN, dir, cfg);  // writes dir/rigdrive.json, starts rigdrived --config
//                                          // dir/rigdrive.json --foreground, output in
//                                          // dir/rigdrived.log; socket: cfg.status.socket
//   json s = d.wait_status(state_is("DISARMED"), 30000);    // poll status until pred holds
//   ASSERT_TRUE(in_state(s, "DISARMED")) << s.dump() << d.log_tail();
//   const json r = d.call("arm");                           // one request, the whole reply
//   ASSERT_TRUE(r.contains("result")) << r.dump();
//   const auto rc = d.stop(20000);                          // SIGTERM, wait: the exit code
//   ASSERT_TRUE(rc.has_value()) << d.log_tail();
//   EXPECT_EQ(*rc, 0) << d.log_tail();
//
// Nothing here hangs: every request has a timeout (5 s unless given), every wait its timeout_ms,
// a Rigdrived's wait ends at once when the daemon has exited, and a daemon still running at the
// end of its scope is SIGKILLed (Child). Nothing here asserts either: a wait returns the last
// status it saw (null when none answered), a request the daemon's whole reply ({"no_answer":
// why} when it did not answer, never a throw), for the test to assert on and to print with the
// daemon's log (log_tail()) when the assertion fails.
#pragma once

#include <chrono>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "process.hpp"
#include "rigdrive/daemon/status_client.hpp"

namespace rigdrive::test {

using nlohmann::json;

inline std::string env_or(const char* name, const char* dflt) {
  const char* v = std::getenv(name);
  return v && *v ? v : dflt;
}

// A fresh directory $TMPDIR/<tag>-XXXXXX (TMPDIR defaults to /tmp); "" when it cannot be made.
inline std::string make_temp_dir(const char* tag) {
  std::string tmpl = env_or("TMPDIR", "/tmp") + "/" + tag + "-XXXXXX";
  if (::mkdtemp(tmpl.data()) == nullptr) return {};
  return tmpl;
}

// One request on a fresh connection to the status socket: the whole reply ({"result": ..} or
// {"error": ..}), or {"no_answer": why} when the daemon did not answer within timeout_ms.
inline json call(const std::string& sock, const std::string& method,
                 const json& params = json::object(), int timeout_ms = 5000) {
  try {
    daemon::StatusClient c(sock);
    return c.call(method, params, timeout_ms);
  } catch (const std::exception& e) {
    return {{"no_answer", e.what()}};
  }
}

// The status (the reply's result), null when there is none.
inline json status_of(const std::string& sock) {
  const json r = call(sock, "status");
  return r.is_object() && r.contains("result") ? r["result"] : json();
}

inline bool in_state(const json& s, const char* name) {
  return s.is_object() && s.value("state", "") == name;
}

// The predicate "in state `name`", for wait_status.
inline auto state_is(std::string name) {
  return [name = std::move(name)](const json& s) { return in_state(s, name.c_str()); };
}

namespace detail {
// Polls status every every_ms until pred(status) or timeout_ms; stops early when `process` (if
// any) has exited. Returns the last status seen (the one pred accepted, if it did).
template <typename Pred>
json poll_status(const std::string& sock, Pred&& pred, int timeout_ms, int every_ms,
                 Child* process) {
  json s;
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < until && (process == nullptr || process->running())) {
    s = status_of(sock);
    if (s.is_object() && pred(s)) return s;
    if (process != nullptr && process->wait_for(0)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(every_ms));
  }
  return s;
}
}  // namespace detail

// Polls the status socket every every_ms until pred(status) or timeout_ms; returns the last
// status seen (null if none answered).
template <typename Pred>
json wait_status(const std::string& sock, Pred pred, int timeout_ms, int every_ms = 50) {
  return detail::poll_status(sock, pred, timeout_ms, every_ms, nullptr);
}

// rigdrived as a child process (a Child: signal, wait_for, stop, log_tail).
class Rigdrived : public Child {
 public:
  // Writes cfg to dir/rigdrive.json and starts `bin --config dir/rigdrive.json --foreground
  // extra...`, its output in log_path (default dir/rigdrived.log). The status socket is
  // cfg.status.socket.
  Rigdrived(const std::string& bin, const std::string& dir, const json& cfg,
            std::vector<std::string> extra = {}, const std::string& log_path = {})
      : Child(argv(bin, write_config(dir, cfg), std::move(extra)),
              log_path.empty() ? dir + "/rigdrived.log" : log_path),
        sock_(cfg.at("status").at("socket").get<std::string>()) {}

  const std::string& sock() const { return sock_; }
  json call(const std::string& method, const json& params = json::object(),
            int timeout_ms = 5000) const {
    return test::call(sock_, method, params, timeout_ms);
  }
  json status() const { return status_of(sock_); }
  // As wait_status(sock, ..), and ends at once when the daemon has exited.
  template <typename Pred>
  json wait_status(Pred pred, int timeout_ms, int every_ms = 50) {
    return detail::poll_status(sock_, pred, timeout_ms, every_ms, this);
  }

 private:
  static std::string write_config(const std::string& dir, const json& cfg) {
    const std::string path = dir + "/rigdrive.json";
    std::ofstream(path) << cfg.dump(2);
    return path;
  }
  static std::vector<std::string> argv(const std::string& bin, const std::string& config,
                                       std::vector<std::string> extra) {
    std::vector<std::string> a{bin, "--config", config, "--foreground"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }

  std::string sock_;
};

}  // namespace rigdrive::test
