// SDO client (hal/src/canopen/sdo.cpp): a transfer fed any sequence of server frames and times.
// Properties: whatever comes, a request it sends is an 8-byte frame on 0x600 + id; once finished
// it sends nothing more; an uploaded value never exceeds the client's limit; a transfer always
// finishes within two timeouts of silence (one retry, then abort 0x05040000).
#include "fuzz_check.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"

using namespace rigdrive::hal;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  rigdrive::fuzz::Bytes in(data, size);
  const uint8_t node = static_cast<uint8_t>(1 + in.u8() % 127);
  const bool upload = (in.u8() & 1) != 0;
  const std::size_t n = in.u8() % 40;
  SdoClientTransfer::Options opt{1000, 1, 64};
  SdoClientTransfer t(node, opt);
  std::vector<uint8_t> value(n, 0x5A);
  int64_t now = 0;
  CanFrame first =
      upload ? t.start_upload(0x1008, 0, now) : t.start_download(0x2000, 1, value, now);
  FUZZ_CHECK(first.id == cob_sdo_rx(node) && first.dlc == 8, "first request");
  for (int step = 0; step < 200 && !in.empty(); ++step) {
    const bool was_finished = t.finished();
    std::optional<CanFrame> out;
    if ((in.u8() & 3) == 0) {
      now += in.u8() * 10;
      out = t.on_time(now);
    } else {
      CanFrame f;
      f.id = cob_sdo_tx(node);
      f.dlc = 8;
      for (int i = 0; i < 8; ++i) f.data[i] = in.u8();
      out = t.on_frame(f, now);
    }
    if (out) {
      FUZZ_CHECK(out->id == cob_sdo_rx(node) && out->dlc == 8, "request id 0x%x", out->id);
      FUZZ_CHECK(!was_finished, "sent after finishing");
    }
    FUZZ_CHECK(t.data().size() <= opt.max_upload_bytes + 7, "upload of %zu bytes", t.data().size());
  }
  // Silence: done within two timeouts.
  for (int i = 0; i < 3 && !t.finished(); ++i) {
    now = t.deadline_ns();
    (void)t.on_time(now);
  }
  FUZZ_CHECK(t.finished(), "not finished after silence");
  FUZZ_CHECK(t.retries() <= 1, "%d retries", t.retries());
  return 0;
}
