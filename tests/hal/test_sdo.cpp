// SDO (CiA 301 §7.2.4): command bytes as the standard lays them out, expedited and segmented
// transfers between our client and our server on the fake bus (toggle bits seen on the wire),
// aborts in both directions, timeouts with exactly one retry, wrong sizes.
#include <gtest/gtest.h>

#include <map>
#include <string>
#include <utility>

#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"

namespace rigdrive::hal {
namespace {

constexpr uint8_t kNode = 0x10;

CanFrame raw(uint32_t id, std::array<uint8_t, 8> d) {
  CanFrame f;
  f.id = id;
  f.dlc = 8;
  f.data = d;
  return f;
}

// A test object dictionary: byte strings by (index, sub); some read-only.
struct MapOd final : SdoObjectAccess {
  std::map<std::pair<uint16_t, uint8_t>, std::vector<uint8_t>> objects;
  std::map<std::pair<uint16_t, uint8_t>, bool> read_only;
  uint32_t sdo_read(uint16_t index, uint8_t sub, std::vector<uint8_t>& out) override {
    auto it = objects.find({index, sub});
    if (it == objects.end()) return sdo_abort::kNoObject;
    out = it->second;
    return 0;
  }
  uint32_t sdo_write(uint16_t index, uint8_t sub, std::span<const uint8_t> data) override {
    auto it = objects.find({index, sub});
    if (it == objects.end()) return sdo_abort::kNoObject;
    if (read_only[{index, sub}]) return sdo_abort::kReadOnly;
    it->second.assign(data.begin(), data.end());
    return 0;
  }
};

// Client, server and a sniffer on one manual-clock fake bus.
struct Rig {
  FakeBus bus;
  FakeEndpoint& client = bus.add_endpoint();
  FakeEndpoint& server_end = bus.add_endpoint();
  FakeEndpoint& sniffer = bus.add_endpoint();
  MapOd od;
  SdoServer server{kNode, od};
  int ignore_requests = 0;  // the server drops this many requests (silence -> client timeout)
  SdoChannel channel{client, kNode, SdoClientTransfer::Options{10'000'000, 1, 65536}};

  Rig() {
    channel.now = [this] { return bus.now_ns(); };
    channel.pump = [this](int64_t now) { serve(now); };
  }
  void serve(int64_t now) {
    CanFrame f;
    while (server_end.receive(f, now) == ReceiveResult::frame) {
      if (ignore_requests > 0 && f.id == cob_sdo_rx(kNode)) {
        --ignore_requests;
        continue;
      }
      if (auto r = server.on_frame(f)) server_end.send(*r);
    }
  }
  std::vector<CanFrame> wire() {
    std::vector<CanFrame> v;
    CanFrame f;
    while (sniffer.receive(f, bus.now_ns()) == ReceiveResult::frame) v.push_back(f);
    return v;
  }
};

TEST(SdoCodec, CommandBytesOfTheStandard) {
  SdoMessage m;
  // Initiate upload request: ccs 2 -> 0x40, index little-endian, sub.
  m.kind = SdoKind::initiate;
  m.upload = true;
  m.index = 0x1018;
  m.sub = 0x01;
  CanFrame f = encode_sdo_request(kNode, m);
  EXPECT_EQ(f.id, 0x610u);
  EXPECT_EQ(f.dlc, 8);
  EXPECT_EQ(f.data, (std::array<uint8_t, 8>{0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0}));
  // Expedited download with size, 1/2/4 bytes: 0x2F, 0x2B, 0x23.
  m = SdoMessage{};
  m.index = 0x6060;
  m.expedited = true;
  m.size_indicated = true;
  m.length = 1;
  m.data[0] = 10;
  EXPECT_EQ(encode_sdo_request(kNode, m).data,
            (std::array<uint8_t, 8>{0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0}));
  m.length = 2;
  EXPECT_EQ(encode_sdo_request(kNode, m).data[0], 0x2B);
  m.length = 4;
  EXPECT_EQ(encode_sdo_request(kNode, m).data[0], 0x23);
  // Segmented download initiate with size 11: 0x21, size in bytes 4..7.
  m = SdoMessage{};
  m.index = 0x1008;
  m.size_indicated = true;
  m.size = 11;
  EXPECT_EQ(encode_sdo_request(kNode, m).data,
            (std::array<uint8_t, 8>{0x21, 0x08, 0x10, 0x00, 11, 0, 0, 0}));
  // Upload segment requests: 0x60 then 0x70 (toggle).
  m = SdoMessage{};
  m.kind = SdoKind::segment;
  m.upload = true;
  EXPECT_EQ(encode_sdo_request(kNode, m).data[0], 0x60);
  m.toggle = true;
  EXPECT_EQ(encode_sdo_request(kNode, m).data[0], 0x70);
  // Upload segment response, last, toggle 1, 3 bytes: t=0x10 | n=4<<1 | c=1 = 0x19.
  m = SdoMessage{};
  m.kind = SdoKind::segment;
  m.upload = true;
  m.toggle = true;
  m.last = true;
  m.length = 3;
  f = encode_sdo_response(kNode, m);
  EXPECT_EQ(f.id, 0x590u);
  EXPECT_EQ(f.data[0], 0x19);
  // Download responses: initiate 0x60, segment 0x20 / 0x30.
  m = SdoMessage{};
  m.index = 0x1017;
  EXPECT_EQ(encode_sdo_response(kNode, m).data,
            (std::array<uint8_t, 8>{0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0}));
  m.kind = SdoKind::segment;
  m.toggle = true;
  EXPECT_EQ(encode_sdo_response(kNode, m).data[0], 0x30);
  // Abort: 0x80, mux, code little-endian.
  m = SdoMessage{};
  m.kind = SdoKind::abort;
  m.index = 0x2000;
  m.sub = 3;
  m.abort_code = 0x06020000;
  EXPECT_EQ(encode_sdo_response(kNode, m).data,
            (std::array<uint8_t, 8>{0x80, 0x00, 0x20, 0x03, 0x00, 0x00, 0x02, 0x06}));
}

TEST(SdoCodec, DecodesServerFramesByteByByte) {
  SdoMessage m;
  // Expedited upload response, 2 bytes (n = 2): 0x4B.
  ASSERT_EQ(decode_sdo_response(kNode, raw(0x590, {0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0, 0}), m),
            SdoDecodeError::ok);
  EXPECT_EQ(m.kind, SdoKind::initiate);
  EXPECT_TRUE(m.upload);
  EXPECT_TRUE(m.expedited);
  EXPECT_EQ(m.index, 0x6041);
  EXPECT_EQ(m.length, 2);
  EXPECT_EQ(m.data[0], 0x37);
  EXPECT_EQ(m.data[1], 0x02);
  // Expedited without size: 4 bytes of data, size not indicated.
  ASSERT_EQ(decode_sdo_response(kNode, raw(0x590, {0x42, 0x00, 0x10, 0x00, 1, 2, 3, 4}), m),
            SdoDecodeError::ok);
  EXPECT_FALSE(m.size_indicated);
  EXPECT_EQ(m.length, 4);
  // Segmented upload response with size 0x0105.
  ASSERT_EQ(decode_sdo_response(kNode, raw(0x590, {0x41, 0x08, 0x10, 0x00, 5, 1, 0, 0}), m),
            SdoDecodeError::ok);
  EXPECT_FALSE(m.expedited);
  EXPECT_EQ(m.size, 0x0105u);
  // Abort.
  ASSERT_EQ(
      decode_sdo_response(kNode, raw(0x590, {0x80, 0x00, 0x10, 0x00, 0x11, 0, 0x09, 0x06}), m),
      SdoDecodeError::ok);
  EXPECT_EQ(m.kind, SdoKind::abort);
  EXPECT_EQ(m.abort_code, 0x06090011u);
}

TEST(SdoCodec, RejectsWhatIsNotAnSdoFrame) {
  SdoMessage m;
  CanFrame f = raw(0x590, {0x60, 0, 0, 0, 0, 0, 0, 0});
  f.dlc = 4;
  EXPECT_EQ(decode_sdo_response(kNode, f, m), SdoDecodeError::wrong_dlc);
  EXPECT_EQ(decode_sdo_response(kNode, raw(0x591, {0x60}), m), SdoDecodeError::not_sdo);
  CanFrame rtr = raw(0x590, {});
  rtr.flags = kFrameRtr;
  EXPECT_EQ(decode_sdo_response(kNode, rtr, m), SdoDecodeError::not_sdo);
  // Block upload initiate (ccs 5) and block download (ccs 6): not supported.
  EXPECT_EQ(decode_sdo_request(kNode, raw(0x610, {0xA0, 0, 0x10, 0}), m),
            SdoDecodeError::bad_command);
  EXPECT_EQ(decode_sdo_request(kNode, raw(0x610, {0xC6, 0, 0x10, 0}), m),
            SdoDecodeError::bad_command);
  EXPECT_EQ(decode_sdo_response(kNode, raw(0x590, {0xE0}), m), SdoDecodeError::bad_command);
}

TEST(SdoAbort, StandardTexts) {
  EXPECT_EQ(sdo_abort_text(0x06020000), "object does not exist in the object dictionary");
  EXPECT_EQ(sdo_abort_text(0x05030000), "toggle bit not alternated");
  EXPECT_EQ(sdo_abort_text(0x05040000), "SDO protocol timed out");
  EXPECT_EQ(sdo_abort_text(0x06010002), "attempt to write a read only object");
  EXPECT_EQ(sdo_abort_text(0x06090011), "sub-index does not exist");
  EXPECT_EQ(sdo_abort_text(0x06070010),
            "data type does not match, length of service parameter does not match");
  EXPECT_EQ(sdo_abort_text(0x12345678), "unknown abort code");
  EXPECT_EQ(describe_sdo_abort(0x08000022),
            "0x08000022 (data cannot be transferred or stored to the application because of the "
            "present device state)");
}

TEST(SdoTransfer, ExpeditedUploadAndDownload) {
  Rig r;
  r.od.objects[{0x1000, 0}] = {0x92, 0x01, 0x02, 0x00};
  r.od.objects[{0x6060, 0}] = {0x00};
  const SdoResult up = r.channel.upload(0x1000, 0);
  ASSERT_TRUE(up.ok()) << up.describe();
  EXPECT_EQ(le_value(up.data), 0x00020192u);
  const std::vector<uint8_t> ten = {10};
  const SdoResult down = r.channel.download(0x6060, 0, ten);
  ASSERT_TRUE(down.ok()) << down.describe();
  EXPECT_EQ((r.od.objects[{0x6060, 0}]), ten);
  const auto w = r.wire();
  ASSERT_EQ(w.size(), 4u);
  EXPECT_EQ(w[0].data[0], 0x40);
  EXPECT_EQ(w[1].data[0], 0x43);  // 4 bytes, expedited, size indicated
  EXPECT_EQ(w[2].data, (std::array<uint8_t, 8>{0x2F, 0x60, 0x60, 0x00, 10, 0, 0, 0}));
  EXPECT_EQ(w[3].data[0], 0x60);
}

TEST(SdoTransfer, SegmentedUploadAlternatesToggle) {
  Rig r;
  const std::string name = "rigdrive sim drive v1";  // 21 bytes: 3 segments of 7
  r.od.objects[{0x1008, 0}] = std::vector<uint8_t>(name.begin(), name.end());
  const SdoResult up = r.channel.upload(0x1008, 0);
  ASSERT_TRUE(up.ok()) << up.describe();
  EXPECT_EQ(std::string(up.data.begin(), up.data.end()), name);
  const auto w = r.wire();
  ASSERT_EQ(w.size(), 8u);
  EXPECT_EQ(w[1].data[0], 0x41);  // segmented, size indicated
  EXPECT_EQ(w[1].data[4], 21);
  const uint8_t requests[] = {0x60, 0x70, 0x60};
  const uint8_t responses[] = {0x00, 0x10, 0x01};  // 7 bytes each, last one with c = 1
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(w[2 + 2 * i].id, 0x610u);
    EXPECT_EQ(w[2 + 2 * i].data[0], requests[i]) << i;
    EXPECT_EQ(w[3 + 2 * i].data[0], responses[i]) << i;
  }
}

TEST(SdoTransfer, SegmentedDownloadWithShortLastSegment) {
  Rig r;
  r.od.objects[{0x2001, 2}] = {};
  const std::vector<uint8_t> value = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  const SdoResult down = r.channel.download(0x2001, 2, value);
  ASSERT_TRUE(down.ok()) << down.describe();
  EXPECT_EQ((r.od.objects[{0x2001, 2}]), value);
  const auto w = r.wire();
  ASSERT_EQ(w.size(), 6u);
  EXPECT_EQ(w[0].data[0], 0x21);
  EXPECT_EQ(w[0].data[4], 11);
  EXPECT_EQ(w[2].data[0], 0x00);  // toggle 0, 7 bytes, more to come
  EXPECT_EQ(w[3].data[0], 0x20);
  EXPECT_EQ(w[4].data[0], 0x10 | (3 << 1) | 1);  // toggle 1, 4 bytes (n = 3), last
  EXPECT_EQ(w[5].data[0], 0x30);
}

TEST(SdoTransfer, ServerAbortIsReportedAndNotRetried) {
  Rig r;
  r.od.objects[{0x1018, 1}] = {1, 0, 0, 0};
  r.od.read_only[{0x1018, 1}] = true;
  const SdoResult missing = r.channel.upload(0x6502, 0);
  EXPECT_EQ(missing.status, SdoStatus::aborted_by_server);
  EXPECT_EQ(missing.abort_code, 0x06020000u);
  EXPECT_EQ(missing.retries, 0);
  EXPECT_NE(missing.describe().find("object does not exist"), std::string::npos);
  const std::vector<uint8_t> v = {2, 0, 0, 0};
  const SdoResult ro = r.channel.download(0x1018, 1, v);
  EXPECT_EQ(ro.abort_code, 0x06010002u);
  EXPECT_EQ(r.wire().size(), 4u);  // one request and one abort each
}

TEST(SdoTransfer, TimeoutRetriesOnceThenSucceeds) {
  Rig r;
  r.od.objects[{0x1000, 0}] = {0x92, 0x01, 0, 0};
  r.ignore_requests = 1;
  const int64_t t0 = r.bus.now_ns();
  const SdoResult up = r.channel.upload(0x1000, 0);
  ASSERT_TRUE(up.ok()) << up.describe();
  EXPECT_EQ(up.retries, 1);
  EXPECT_EQ(r.bus.now_ns() - t0, 10'000'000);  // one timeout of 10 ms passed
  const auto w = r.wire();
  ASSERT_EQ(w.size(), 3u);  // request, request again, answer
  EXPECT_EQ(w[0].data, w[1].data);
}

TEST(SdoTransfer, SecondTimeoutAbortsWithTimeoutCode) {
  Rig r;
  r.od.objects[{0x1000, 0}] = {0x92, 0x01, 0, 0};
  r.ignore_requests = 5;
  const SdoResult up = r.channel.upload(0x1000, 0);
  EXPECT_EQ(up.status, SdoStatus::aborted_by_client);
  EXPECT_EQ(up.abort_code, sdo_abort::kTimeout);
  EXPECT_EQ(up.retries, 1);
  const auto w = r.wire();
  ASSERT_EQ(w.size(), 3u);  // two initiate requests, then our abort
  EXPECT_EQ(w[2].data, (std::array<uint8_t, 8>{0x80, 0x00, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05}));
}

TEST(SdoTransfer, TimeoutInTheMiddleOfASegmentedUploadRestartsFromInitiate) {
  SdoClientTransfer t(kNode, {1000, 1, 1024});
  CanFrame f = t.start_upload(0x1008, 0, 0);
  EXPECT_EQ(f.data[0], 0x40);
  auto next = t.on_frame(raw(0x590, {0x41, 0x08, 0x10, 0x00, 10, 0, 0, 0}), 10);
  ASSERT_TRUE(next);
  EXPECT_EQ(next->data[0], 0x60);
  EXPECT_FALSE(t.on_time(500));  // not yet
  next = t.on_time(1010);
  ASSERT_TRUE(next);
  EXPECT_EQ(next->data[0], 0x40);  // the whole transfer again
  EXPECT_EQ(t.status(), SdoStatus::in_progress);
  EXPECT_EQ(t.retries(), 1);
}

TEST(SdoTransfer, WrongToggleFromServerAbortsWithToggleCode) {
  SdoClientTransfer t(kNode);
  t.start_upload(0x1008, 0, 0);
  ASSERT_TRUE(t.on_frame(raw(0x590, {0x41, 0x08, 0x10, 0x00, 10, 0, 0, 0}), 0));
  auto a = t.on_frame(raw(0x590, {0x10, 'a', 'b', 'c', 'd', 'e', 'f', 'g'}), 0);  // toggle 1
  ASSERT_TRUE(a);
  EXPECT_EQ(a->data[0], 0x80);
  EXPECT_EQ(t.status(), SdoStatus::aborted_by_client);
  EXPECT_EQ(t.abort_code(), sdo_abort::kToggleBit);
}

TEST(SdoTransfer, UploadShorterThanIndicatedIsAWrongSize) {
  SdoClientTransfer t(kNode);
  t.start_upload(0x1008, 0, 0);
  ASSERT_TRUE(t.on_frame(raw(0x590, {0x41, 0x08, 0x10, 0x00, 10, 0, 0, 0}), 0));
  // Last segment after 7 bytes: 3 are missing.
  auto a = t.on_frame(raw(0x590, {0x01, 'a', 'b', 'c', 'd', 'e', 'f', 'g'}), 0);
  ASSERT_TRUE(a);
  EXPECT_EQ(t.abort_code(), sdo_abort::kTypeLengthLow);
  // Longer than indicated.
  t.start_upload(0x1008, 0, 0);
  ASSERT_TRUE(t.on_frame(raw(0x590, {0x41, 0x08, 0x10, 0x00, 3, 0, 0, 0}), 0));
  t.on_frame(raw(0x590, {0x01, 'a', 'b', 'c', 'd', 'e', 'f', 'g'}), 0);
  EXPECT_EQ(t.abort_code(), sdo_abort::kTypeLengthHigh);
  // Larger than the client takes.
  SdoClientTransfer small(kNode, {1000, 1, 16});
  small.start_upload(0x1008, 0, 0);
  small.on_frame(raw(0x590, {0x41, 0x08, 0x10, 0x00, 17, 0, 0, 0}), 0);
  EXPECT_EQ(small.abort_code(), sdo_abort::kOutOfMemory);
}

TEST(SdoTransfer, ResponseForAnotherObjectIsAProtocolError) {
  SdoClientTransfer t(kNode);
  t.start_upload(0x1000, 0, 0);
  t.on_frame(raw(0x590, {0x43, 0x18, 0x10, 0x01, 1, 0, 0, 0}), 0);
  EXPECT_EQ(t.status(), SdoStatus::aborted_by_client);
  EXPECT_EQ(t.abort_code(), sdo_abort::kBadCommand);
  // Another node's response is not ours: ignored.
  SdoClientTransfer u(kNode);
  u.start_upload(0x1000, 0, 0);
  EXPECT_FALSE(u.on_frame(raw(0x591, {0x43, 0x00, 0x10, 0x00, 1, 0, 0, 0}), 0));
  EXPECT_EQ(u.status(), SdoStatus::in_progress);
}

TEST(SdoServerSide, AbortsBadRequestsWithStandardCodes) {
  MapOd od;
  od.objects[{0x2000, 0}] = {};
  SdoServer s(kNode, od);
  auto code = [](const std::optional<CanFrame>& f) {
    EXPECT_TRUE(f);
    SdoMessage m;
    EXPECT_EQ(decode_sdo_response(kNode, *f, m), SdoDecodeError::ok);
    EXPECT_EQ(m.kind, SdoKind::abort);
    return m.abort_code;
  };
  // Segment without initiate.
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x00, 1, 2, 3, 4, 5, 6, 7}))), sdo_abort::kBadCommand);
  // Block upload initiate.
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0xA0, 0x00, 0x20, 0x00}))), sdo_abort::kBadCommand);
  // Short frame.
  CanFrame shortf = raw(0x610, {0x40, 0x00, 0x20, 0x00});
  shortf.dlc = 4;
  EXPECT_EQ(code(s.on_frame(shortf)), sdo_abort::kBadCommand);
  // Segmented download: size 9, toggle wrong on the second segment.
  ASSERT_TRUE(s.on_frame(raw(0x610, {0x21, 0x00, 0x20, 0x00, 9, 0, 0, 0})));
  ASSERT_TRUE(s.on_frame(raw(0x610, {0x00, 1, 2, 3, 4, 5, 6, 7})));
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x0B, 8, 9, 0, 0, 0, 0, 0}))), sdo_abort::kToggleBit);
  // Segmented download: indicated 5, delivered 7 -> too long.
  ASSERT_TRUE(s.on_frame(raw(0x610, {0x21, 0x00, 0x20, 0x00, 5, 0, 0, 0})));
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x01, 1, 2, 3, 4, 5, 6, 7}))), sdo_abort::kTypeLengthHigh);
  // Indicated 9, last segment after 7.
  ASSERT_TRUE(s.on_frame(raw(0x610, {0x21, 0x00, 0x20, 0x00, 9, 0, 0, 0})));
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x01, 1, 2, 3, 4, 5, 6, 7}))), sdo_abort::kTypeLengthLow);
  // The object dictionary's own answer goes through.
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x40, 0x01, 0x20, 0x00}))), sdo_abort::kNoObject);
  // Frames for other nodes: no answer.
  EXPECT_FALSE(s.on_frame(raw(0x611, {0x40, 0x00, 0x20, 0x00})));
  // A client abort ends the transfer silently.
  ASSERT_TRUE(s.on_frame(raw(0x610, {0x21, 0x00, 0x20, 0x00, 9, 0, 0, 0})));
  EXPECT_FALSE(s.on_frame(raw(0x610, {0x80, 0x00, 0x20, 0x00, 0, 0, 4, 5})));
  EXPECT_EQ(code(s.on_frame(raw(0x610, {0x00, 1, 2, 3, 4, 5, 6, 7}))), sdo_abort::kBadCommand);
}

TEST(SdoTransfer, OtherFramesDuringATransferGoToTheHandler) {
  Rig r;
  r.od.objects[{0x1000, 0}] = {0x92, 0x01, 0, 0};
  FakeEndpoint& node = r.bus.add_endpoint();
  CanFrame hb;
  hb.id = 0x710;
  hb.dlc = 1;
  hb.data[0] = 0x7F;
  node.send(hb);
  int others = 0;
  r.channel.other = [&](const CanFrame& f) { others += f.id == 0x710 ? 1 : 100; };
  const SdoResult up = r.channel.upload(0x1000, 0);
  EXPECT_TRUE(up.ok()) << up.describe();
  EXPECT_EQ(others, 1);
}

TEST(SdoBytes, LittleEndian) {
  EXPECT_EQ(le_bytes(0x12345678, 4), (std::vector<uint8_t>{0x78, 0x56, 0x34, 0x12}));
  EXPECT_EQ(le_bytes(0xABCD, 3), (std::vector<uint8_t>{0xCD, 0xAB, 0x00}));
  const std::vector<uint8_t> b = {0x01, 0x02};
  EXPECT_EQ(le_value(b), 0x0201u);
  EXPECT_FALSE(le_value(std::vector<uint8_t>(9)));
}

}  // namespace
}  // namespace rigdrive::hal
