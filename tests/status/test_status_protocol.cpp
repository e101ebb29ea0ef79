// Pure parts of the status protocol: request parsing, authorisation rule, /proc groups,
// subscribe rate bounds, and the CLI's readable rendering.
#include <gtest/gtest.h>

#include <rigdrive/daemon/status_format.hpp>
#include <rigdrive/daemon/status_protocol.hpp>

namespace rigdrive::daemon {
namespace {

using nlohmann::json;

TEST(ParseRequest, AcceptsMinimalAndFullRequests) {
  ProtocolError e;
  auto r = parse_request(R"({"method":"status"})", &e);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->id.is_null());
  EXPECT_EQ(r->method, "status");
  EXPECT_TRUE(r->params.is_object());
  r = parse_request(R"({"id":"x","method":"subscribe","params":{"rate_hz":5}})", &e);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, "x");
  EXPECT_EQ(r->params["rate_hz"], 5);
}

TEST(ParseRequest, RejectsEachMalformationWithItsCode) {
  ProtocolError e;
  EXPECT_FALSE(parse_request("{", &e));
  EXPECT_EQ(e.code, status_error::kParseError);
  EXPECT_FALSE(parse_request("\"status\"", &e));
  EXPECT_EQ(e.code, status_error::kInvalidRequest);
  EXPECT_FALSE(parse_request(R"({"id":1})", &e));
  EXPECT_EQ(e.code, status_error::kInvalidRequest);
  EXPECT_EQ(e.id, 1);
  EXPECT_FALSE(parse_request(R"({"id":true,"method":"status"})", &e));
  EXPECT_EQ(e.code, status_error::kInvalidRequest);
  EXPECT_TRUE(e.id.is_null());
  EXPECT_FALSE(parse_request(R"({"id":2,"method":"status","params":"x"})", &e));
  EXPECT_EQ(e.code, status_error::kInvalidParams);
  EXPECT_EQ(e.id, 2);
}

TEST(ReplyLines, AreSingleLinesAndSurviveBadUtf8) {
  std::string l = result_line(3, json{{"s", std::string("a\xff\nb")}});
  EXPECT_EQ(l.back(), '\n');
  EXPECT_EQ(l.find('\n'), l.size() - 1) << "embedded newline would break framing";
  auto back = json::parse(l);
  EXPECT_EQ(back["id"], 3);
  auto err = json::parse(error_line("q", status_error::kMethodNotFound, "nope"));
  EXPECT_EQ(err["error"]["code"], status_error::kMethodNotFound);
  EXPECT_EQ(err["id"], "q");
  auto n = json::parse(notification_line("status", json{{"a", 1}}));
  EXPECT_FALSE(n.contains("id"));
  EXPECT_EQ(n["params"]["a"], 1);
}

TEST(PeerMayControl, RootAlwaysGroupMembersOnlyWithConfiguredGid) {
  PeerCredentials root{1, 0, 0, {}};
  PeerCredentials user{2, 1000, 1000, {27, 100}};
  EXPECT_TRUE(peer_may_control(root, std::nullopt));
  EXPECT_FALSE(peer_may_control(user, std::nullopt));
  EXPECT_TRUE(peer_may_control(user, gid_t{100}));   // supplementary
  EXPECT_TRUE(peer_may_control(user, gid_t{1000}));  // primary
  EXPECT_FALSE(peer_may_control(user, gid_t{101}));
  EXPECT_TRUE(is_control_method("arm"));
  EXPECT_FALSE(is_control_method("status"));
}

TEST(ProcStatusGroups, ParsesTheGroupsLine) {
  auto g = parse_proc_status_groups("Name:\tx\nUid:\t1 1 1 1\nGroups:\t4 24 27 \nNgid:\t0\n");
  ASSERT_TRUE(g);
  EXPECT_EQ(*g, (std::vector<gid_t>{4, 24, 27}));
  auto empty = parse_proc_status_groups("Groups:\n");
  ASSERT_TRUE(empty);
  EXPECT_TRUE(empty->empty());
  EXPECT_FALSE(parse_proc_status_groups("Name:\tx\n"));
  EXPECT_FALSE(parse_proc_status_groups("Groups:\t4 x\n"));
}

TEST(SubscribeRate, DefaultsAndBounds) {
  RateLimits lim;
  std::string why;
  EXPECT_EQ(parse_subscribe_rate(json::object(), lim, &why), lim.default_hz);
  EXPECT_EQ(parse_subscribe_rate(json{{"rate_hz", 10}}, lim, &why), 10.0);
  EXPECT_FALSE(parse_subscribe_rate(json{{"rate_hz", lim.max_hz * 2}}, lim, &why));
  EXPECT_NE(why.find("rate_hz"), std::string::npos);
  EXPECT_FALSE(parse_subscribe_rate(json{{"rate_hz", -1}}, lim, &why));
  EXPECT_FALSE(parse_subscribe_rate(json{{"rate_hz", "x"}}, lim, &why));
  EXPECT_EQ(why, "\"rate_hz\" must be a number");
}

TEST(StatusFormat, LabelsAndScalars) {
  EXPECT_EQ(display_label("theta_f_norm"), "‖Θ_f‖");
  EXPECT_EQ(display_label("uptime_s"), "uptime [s]");
  EXPECT_EQ(display_label("state"), "state");
  EXPECT_EQ(format_scalar(json(1.0 / 3.0)), "0.333333");
  EXPECT_EQ(format_scalar(json(42)), "42");
  EXPECT_EQ(format_scalar(json("RUNNING")), "RUNNING");
  EXPECT_EQ(format_scalar(json(nullptr)), "-");
}

TEST(StatusFormat, StateFirstSectionsIndentedEveryKeyShown) {
  json s{{"aaa_extra", 1},
         {"state", "FAULT"},
         {"fault_cause", "heartbeat timeout (drive)"},
         {"x", {1.5, 2, 3}},
         {"bus", {{"rx", 10}, {"tx", 12}, {"state", "error-active"}}},
         {"nodes", json::array({{{"id", 16}, {"alive", true}}})}};
  std::string out = render_json(s);
  EXPECT_EQ(out.rfind("state:", 0), 0u) << out;
  EXPECT_LT(out.find("fault_cause"), out.find("aaa_extra")) << out;
  EXPECT_NE(out.find("[1.5, 2, 3]"), std::string::npos) << out;
  EXPECT_NE(out.find("bus:\n  rx:"), std::string::npos) << out;
  EXPECT_NE(out.find("alive"), std::string::npos) << out;
  EXPECT_NE(out.find("aaa_extra"), std::string::npos) << out;
}

}  // namespace
}  // namespace rigdrive::daemon
