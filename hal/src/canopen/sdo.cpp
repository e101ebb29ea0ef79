#include "rigdrive/hal/canopen/sdo.hpp"

#include <algorithm>
#include <cstdio>

namespace rigdrive::hal {

std::string hex_text(uint64_t value, int digits) {
  char b[24];
  std::snprintf(b, sizeof b, "0x%0*llX", digits, static_cast<unsigned long long>(value));
  return b;
}

std::string object_text(uint16_t index, uint8_t sub) {
  return hex_text(index, 4) + "sub" + std::to_string(sub);
}

namespace {
struct AbortText {
  uint32_t code;
  std::string_view text;
};
// CiA 301 table 22 (SDO abort codes), in the standard's order.
constexpr AbortText kAbortTexts[] = {
    {sdo_abort::kToggleBit, "toggle bit not alternated"},
    {sdo_abort::kTimeout, "SDO protocol timed out"},
    {sdo_abort::kBadCommand, "client/server command specifier not valid or unknown"},
    {sdo_abort::kBlockSize, "invalid block size"},
    {sdo_abort::kBlockSequence, "invalid sequence number"},
    {sdo_abort::kBlockCrc, "CRC error"},
    {sdo_abort::kOutOfMemory, "out of memory"},
    {sdo_abort::kUnsupportedAccess, "unsupported access to an object"},
    {sdo_abort::kWriteOnly, "attempt to read a write only object"},
    {sdo_abort::kReadOnly, "attempt to write a read only object"},
    {sdo_abort::kNoObject, "object does not exist in the object dictionary"},
    {sdo_abort::kNotMappable, "object cannot be mapped to the PDO"},
    {sdo_abort::kPdoLength,
     "the number and length of the objects to be mapped would exceed PDO length"},
    {sdo_abort::kParameterIncompatible, "general parameter incompatibility reason"},
    {sdo_abort::kInternalIncompatible, "general internal incompatibility in the device"},
    {sdo_abort::kHardware, "access failed due to an hardware error"},
    {sdo_abort::kTypeLength,
     "data type does not match, length of service parameter does not match"},
    {sdo_abort::kTypeLengthHigh, "data type does not match, length of service parameter too high"},
    {sdo_abort::kTypeLengthLow, "data type does not match, length of service parameter too low"},
    {sdo_abort::kNoSubIndex, "sub-index does not exist"},
    {sdo_abort::kValueRange, "invalid value for parameter (download only)"},
    {sdo_abort::kValueHigh, "value of parameter written too high (download only)"},
    {sdo_abort::kValueLow, "value of parameter written too low (download only)"},
    {sdo_abort::kMaxBelowMin, "maximum value is less than minimum value"},
    {sdo_abort::kNoResource, "resource not available: SDO connection"},
    {sdo_abort::kGeneral, "general error"},
    {sdo_abort::kStore, "data cannot be transferred or stored to the application"},
    {sdo_abort::kStoreLocal,
     "data cannot be transferred or stored to the application because of local control"},
    {sdo_abort::kStoreState,
     "data cannot be transferred or stored to the application because of the present device state"},
    {sdo_abort::kNoOd,
     "object dictionary dynamic generation fails or no object dictionary is present"},
    {sdo_abort::kNoData, "no data available"},
};

void put_u32(CanFrame& f, int at, uint32_t v) noexcept {
  for (int i = 0; i < 4; ++i) f.data[at + i] = static_cast<uint8_t>((v >> (8 * i)) & 0xFF);
}
uint32_t get_u32(const CanFrame& f, int at) noexcept {
  uint32_t u = 0;
  for (int i = 0; i < 4; ++i) u |= static_cast<uint32_t>(f.data[at + i]) << (8 * i);
  return u;
}
void put_mux(CanFrame& f, uint16_t index, uint8_t sub) noexcept {
  f.data[1] = static_cast<uint8_t>(index & 0xFF);
  f.data[2] = static_cast<uint8_t>(index >> 8);
  f.data[3] = sub;
}
void get_mux(const CanFrame& f, SdoMessage& m) noexcept {
  m.index = static_cast<uint16_t>(f.data[1] | (f.data[2] << 8));
  m.sub = f.data[3];
}
CanFrame sdo_frame(uint32_t id) noexcept {
  CanFrame f;
  f.id = id;
  f.dlc = 8;
  return f;
}

// Initiate with data (download request ccs=1, upload response scs=2): x nn e s.
void encode_initiate_data(CanFrame& f, uint8_t cs, const SdoMessage& m) noexcept {
  uint8_t b = static_cast<uint8_t>(cs << 5);
  if (m.expedited) {
    b |= 0x02;
    const uint8_t len = std::clamp<uint8_t>(m.length, 1, 4);
    if (m.size_indicated) b |= static_cast<uint8_t>(0x01 | ((4 - len) << 2));
    for (int i = 0; i < len; ++i) f.data[4 + i] = m.data[i];
  } else if (m.size_indicated) {
    b |= 0x01;
    put_u32(f, 4, m.size);
  }
  f.data[0] = b;
  put_mux(f, m.index, m.sub);
}
void decode_initiate_data(const CanFrame& f, SdoMessage& m) noexcept {
  const uint8_t b = f.data[0];
  m.kind = SdoKind::initiate;
  get_mux(f, m);
  m.expedited = (b & 0x02) != 0;
  m.size_indicated = (b & 0x01) != 0;
  if (m.expedited) {
    m.length = m.size_indicated ? static_cast<uint8_t>(4 - ((b >> 2) & 0x03)) : 4;
    for (int i = 0; i < m.length; ++i) m.data[i] = f.data[4 + i];
  } else if (m.size_indicated) {
    m.size = get_u32(f, 4);
  }
}
// Segment with data (download request ccs=0, upload response scs=0): t nnn c.
void encode_segment_data(CanFrame& f, const SdoMessage& m) noexcept {
  const uint8_t len = std::min<uint8_t>(m.length, 7);
  f.data[0] = static_cast<uint8_t>((m.toggle ? 0x10 : 0) | ((7 - len) << 1) | (m.last ? 1 : 0));
  for (int i = 0; i < len; ++i) f.data[1 + i] = m.data[i];
}
void decode_segment_data(const CanFrame& f, SdoMessage& m) noexcept {
  const uint8_t b = f.data[0];
  m.kind = SdoKind::segment;
  m.toggle = (b & 0x10) != 0;
  m.last = (b & 0x01) != 0;
  m.length = static_cast<uint8_t>(7 - ((b >> 1) & 0x07));
  for (int i = 0; i < m.length; ++i) m.data[i] = f.data[1 + i];
}
void encode_abort(CanFrame& f, const SdoMessage& m) noexcept {
  f.data[0] = 0x80;
  put_mux(f, m.index, m.sub);
  put_u32(f, 4, m.abort_code);
}
SdoDecodeError check_frame(const CanFrame& f, uint32_t id) noexcept {
  if (f.id != id || (f.flags & (kFrameExtended | kFrameRtr | kFrameError)) != 0) {
    return SdoDecodeError::not_sdo;
  }
  if (f.dlc != 8) return SdoDecodeError::wrong_dlc;
  return SdoDecodeError::ok;
}
}  // namespace

std::string_view sdo_abort_text(uint32_t code) noexcept {
  for (const auto& a : kAbortTexts) {
    if (a.code == code) return a.text;
  }
  return "unknown abort code";
}

std::vector<uint32_t> sdo_abort_codes() {
  std::vector<uint32_t> out;
  for (const auto& a : kAbortTexts) out.push_back(a.code);
  return out;
}

std::string describe_sdo_abort(uint32_t code) {
  char hex[16];
  std::snprintf(hex, sizeof hex, "0x%08X", static_cast<unsigned>(code));
  return std::string(hex) + " (" + std::string(sdo_abort_text(code)) + ")";
}

std::string_view to_string(SdoDecodeError e) noexcept {
  switch (e) {
    case SdoDecodeError::ok:
      return "ok";
    case SdoDecodeError::not_sdo:
      return "not an SDO frame of this node";
    case SdoDecodeError::wrong_dlc:
      return "SDO frame not 8 bytes long";
    case SdoDecodeError::bad_command:
      return "unknown or unsupported SDO command specifier";
    case SdoDecodeError::bad_length:
      return "SDO length not valid";
  }
  return "unknown";
}

std::string_view to_string(SdoStatus s) noexcept {
  switch (s) {
    case SdoStatus::idle:
      return "idle";
    case SdoStatus::in_progress:
      return "in progress";
    case SdoStatus::done:
      return "done";
    case SdoStatus::aborted_by_server:
      return "aborted by server";
    case SdoStatus::aborted_by_client:
      return "aborted by client";
  }
  return "unknown";
}

CanFrame encode_sdo_request(uint8_t node, const SdoMessage& m) noexcept {
  CanFrame f = sdo_frame(cob_sdo_rx(node));
  switch (m.kind) {
    case SdoKind::initiate:
      if (m.upload) {
        f.data[0] = 0x40;  // ccs 2
        put_mux(f, m.index, m.sub);
      } else {
        encode_initiate_data(f, 1, m);
      }
      break;
    case SdoKind::segment:
      if (m.upload) {
        f.data[0] = static_cast<uint8_t>(0x60 | (m.toggle ? 0x10 : 0));  // ccs 3
      } else {
        encode_segment_data(f, m);  // ccs 0
      }
      break;
    case SdoKind::abort:
      encode_abort(f, m);
      break;
  }
  return f;
}

CanFrame encode_sdo_response(uint8_t node, const SdoMessage& m) noexcept {
  CanFrame f = sdo_frame(cob_sdo_tx(node));
  switch (m.kind) {
    case SdoKind::initiate:
      if (m.upload) {
        encode_initiate_data(f, 2, m);
      } else {
        f.data[0] = 0x60;  // scs 3
        put_mux(f, m.index, m.sub);
      }
      break;
    case SdoKind::segment:
      if (m.upload) {
        encode_segment_data(f, m);  // scs 0
      } else {
        f.data[0] = static_cast<uint8_t>(0x20 | (m.toggle ? 0x10 : 0));  // scs 1
      }
      break;
    case SdoKind::abort:
      encode_abort(f, m);
      break;
  }
  return f;
}

SdoDecodeError decode_sdo_request(uint8_t node, const CanFrame& f, SdoMessage& out) noexcept {
  if (auto e = check_frame(f, cob_sdo_rx(node)); e != SdoDecodeError::ok) return e;
  out = SdoMessage{};
  switch (f.data[0] >> 5) {
    case 0:
      out.upload = false;
      decode_segment_data(f, out);
      return SdoDecodeError::ok;
    case 1:
      out.upload = false;
      decode_initiate_data(f, out);
      return SdoDecodeError::ok;
    case 2:
      out.upload = true;
      out.kind = SdoKind::initiate;
      get_mux(f, out);
      return SdoDecodeError::ok;
    case 3:
      out.upload = true;
      out.kind = SdoKind::segment;
      out.toggle = (f.data[0] & 0x10) != 0;
      return SdoDecodeError::ok;
    case 4:
      out.kind = SdoKind::abort;
      get_mux(f, out);
      out.abort_code = get_u32(f, 4);
      return SdoDecodeError::ok;
    default:  // 5, 6: block download/upload; 7: reserved
      get_mux(f, out);
      return SdoDecodeError::bad_command;
  }
}

SdoDecodeError decode_sdo_response(uint8_t node, const CanFrame& f, SdoMessage& out) noexcept {
  if (auto e = check_frame(f, cob_sdo_tx(node)); e != SdoDecodeError::ok) return e;
  out = SdoMessage{};
  switch (f.data[0] >> 5) {
    case 0:
      out.upload = true;
      decode_segment_data(f, out);
      return SdoDecodeError::ok;
    case 1:
      out.upload = false;
      out.kind = SdoKind::segment;
      out.toggle = (f.data[0] & 0x10) != 0;
      return SdoDecodeError::ok;
    case 2:
      out.upload = true;
      decode_initiate_data(f, out);
      return SdoDecodeError::ok;
    case 3:
      out.upload = false;
      out.kind = SdoKind::initiate;
      get_mux(f, out);
      return SdoDecodeError::ok;
    case 4:
      out.kind = SdoKind::abort;
      get_mux(f, out);
      out.abort_code = get_u32(f, 4);
      return SdoDecodeError::ok;
    default:
      return SdoDecodeError::bad_command;
  }
}

// ---- Client
// --------------------------------------------------------------------------------------

CanFrame SdoClientTransfer::initiate_request() const {
  SdoMessage m;
  m.kind = SdoKind::initiate;
  m.upload = upload_;
  m.index = index_;
  m.sub = sub_;
  if (!upload_) {
    m.size_indicated = true;
    if (data_.size() <= 4 && !data_.empty()) {
      m.expedited = true;
      m.length = static_cast<uint8_t>(data_.size());
      std::copy(data_.begin(), data_.end(), m.data.begin());
    } else {
      m.size = static_cast<uint32_t>(data_.size());
    }
  }
  return encode_sdo_request(node_, m);
}

CanFrame SdoClientTransfer::segment_request() const {
  SdoMessage m;
  m.kind = SdoKind::segment;
  m.upload = upload_;
  m.toggle = toggle_;
  if (!upload_) {
    const std::size_t n = std::min<std::size_t>(7, data_.size() - offset_);
    m.length = static_cast<uint8_t>(n);
    std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(offset_), n, m.data.begin());
    m.last = offset_ + n == data_.size();
  }
  return encode_sdo_request(node_, m);
}

CanFrame SdoClientTransfer::abort_with(uint32_t code) {
  status_ = SdoStatus::aborted_by_client;
  abort_code_ = code;
  SdoMessage m;
  m.kind = SdoKind::abort;
  m.index = index_;
  m.sub = sub_;
  m.abort_code = code;
  return encode_sdo_request(node_, m);
}

CanFrame SdoClientTransfer::sent(const CanFrame& f, int64_t now_ns) {
  deadline_ns_ = now_ns + opt_.timeout_ns;
  return f;
}

CanFrame SdoClientTransfer::start_upload(uint16_t index, uint8_t sub, int64_t now_ns) {
  *this = SdoClientTransfer(node_, opt_);
  upload_ = true;
  index_ = index;
  sub_ = sub;
  status_ = SdoStatus::in_progress;
  return sent(initiate_request(), now_ns);
}

CanFrame SdoClientTransfer::start_download(uint16_t index, uint8_t sub,
                                           std::span<const uint8_t> data, int64_t now_ns) {
  *this = SdoClientTransfer(node_, opt_);
  upload_ = false;
  index_ = index;
  sub_ = sub;
  data_.assign(data.begin(), data.end());
  status_ = SdoStatus::in_progress;
  return sent(initiate_request(), now_ns);
}

std::optional<CanFrame> SdoClientTransfer::on_frame(const CanFrame& f, int64_t now_ns) {
  if (status_ != SdoStatus::in_progress || f.id != cob_sdo_tx(node_)) return std::nullopt;
  SdoMessage m;
  const SdoDecodeError e = decode_sdo_response(node_, f, m);
  if (e == SdoDecodeError::not_sdo) return std::nullopt;
  if (e != SdoDecodeError::ok) return abort_with(sdo_abort::kBadCommand);
  if (m.kind == SdoKind::abort) {
    status_ = SdoStatus::aborted_by_server;
    abort_code_ = m.abort_code;
    return std::nullopt;
  }
  if (m.upload != upload_) return abort_with(sdo_abort::kBadCommand);
  return upload_ ? on_upload(m, now_ns) : on_download(m, now_ns);
}

std::optional<CanFrame> SdoClientTransfer::on_upload(const SdoMessage& m, int64_t now_ns) {
  if (!segmented_) {
    if (m.kind != SdoKind::initiate) return abort_with(sdo_abort::kBadCommand);
    if (m.index != index_ || m.sub != sub_) return abort_with(sdo_abort::kBadCommand);
    if (m.expedited) {
      data_.assign(m.data.begin(), m.data.begin() + m.length);
      status_ = SdoStatus::done;
      return std::nullopt;
    }
    if (m.size_indicated) {
      if (m.size > opt_.max_upload_bytes) return abort_with(sdo_abort::kOutOfMemory);
      expected_size_ = m.size;
    }
    segmented_ = true;
    toggle_ = false;
    return sent(segment_request(), now_ns);
  }
  if (m.kind != SdoKind::segment) return abort_with(sdo_abort::kBadCommand);
  if (m.toggle != toggle_) return abort_with(sdo_abort::kToggleBit);
  data_.insert(data_.end(), m.data.begin(), m.data.begin() + m.length);
  if (data_.size() > opt_.max_upload_bytes) return abort_with(sdo_abort::kOutOfMemory);
  if (expected_size_ && data_.size() > *expected_size_) {
    return abort_with(sdo_abort::kTypeLengthHigh);
  }
  if (m.last) {
    if (expected_size_ && data_.size() != *expected_size_) {
      return abort_with(sdo_abort::kTypeLengthLow);
    }
    status_ = SdoStatus::done;
    return std::nullopt;
  }
  toggle_ = !toggle_;
  return sent(segment_request(), now_ns);
}

std::optional<CanFrame> SdoClientTransfer::on_download(const SdoMessage& m, int64_t now_ns) {
  if (!segmented_) {
    if (m.kind != SdoKind::initiate) return abort_with(sdo_abort::kBadCommand);
    if (m.index != index_ || m.sub != sub_) return abort_with(sdo_abort::kBadCommand);
    if (data_.size() <= 4 && !data_.empty()) {
      status_ = SdoStatus::done;
      return std::nullopt;
    }
    segmented_ = true;
    toggle_ = false;
    offset_ = 0;
    last_chunk_ = std::min<std::size_t>(7, data_.size());
    return sent(segment_request(), now_ns);
  }
  if (m.kind != SdoKind::segment) return abort_with(sdo_abort::kBadCommand);
  if (m.toggle != toggle_) return abort_with(sdo_abort::kToggleBit);
  offset_ += last_chunk_;
  if (offset_ >= data_.size()) {
    status_ = SdoStatus::done;
    return std::nullopt;
  }
  toggle_ = !toggle_;
  last_chunk_ = std::min<std::size_t>(7, data_.size() - offset_);
  return sent(segment_request(), now_ns);
}

std::optional<CanFrame> SdoClientTransfer::on_time(int64_t now_ns) {
  if (status_ != SdoStatus::in_progress || now_ns < deadline_ns_) return std::nullopt;
  if (retries_ < opt_.max_retries) {
    ++retries_;
    segmented_ = false;
    toggle_ = false;
    offset_ = 0;
    expected_size_.reset();
    if (upload_) data_.clear();
    return sent(initiate_request(), now_ns);
  }
  return abort_with(sdo_abort::kTimeout);
}

// ---- Server
// --------------------------------------------------------------------------------------

CanFrame SdoServer::abort_frame(uint32_t code) {
  phase_ = Phase::none;
  SdoMessage m;
  m.kind = SdoKind::abort;
  m.index = index_;
  m.sub = sub_;
  m.abort_code = code;
  return encode_sdo_response(node_, m);
}

void SdoServer::reset() noexcept {
  phase_ = Phase::none;
  buf_.clear();
  offset_ = 0;
}

std::optional<CanFrame> SdoServer::on_frame(const CanFrame& f) {
  SdoMessage m;
  const SdoDecodeError e = decode_sdo_request(node_, f, m);
  if (e == SdoDecodeError::not_sdo) return std::nullopt;
  if (e == SdoDecodeError::wrong_dlc) return abort_frame(sdo_abort::kBadCommand);
  if (e != SdoDecodeError::ok) {
    index_ = m.index;
    sub_ = m.sub;
    return abort_frame(sdo_abort::kBadCommand);
  }
  SdoMessage r;
  switch (m.kind) {
    case SdoKind::abort:
      phase_ = Phase::none;
      return std::nullopt;
    case SdoKind::initiate:
      index_ = m.index;
      sub_ = m.sub;
      r.index = m.index;
      r.sub = m.sub;
      r.kind = SdoKind::initiate;
      r.upload = m.upload;
      if (!m.upload) {
        if (m.expedited) {
          phase_ = Phase::none;
          const uint32_t code =
              od_->sdo_write(m.index, m.sub, std::span<const uint8_t>(m.data.data(), m.length));
          if (code != 0) return abort_frame(code);
          return encode_sdo_response(node_, r);
        }
        phase_ = Phase::download;
        size_ = m.size_indicated ? std::optional<uint32_t>(m.size) : std::nullopt;
        buf_.clear();
        toggle_ = false;
        return encode_sdo_response(node_, r);
      }
      buf_.clear();
      if (const uint32_t code = od_->sdo_read(m.index, m.sub, buf_); code != 0) {
        return abort_frame(code);
      }
      if (buf_.size() <= 4 && !buf_.empty()) {
        phase_ = Phase::none;
        r.expedited = true;
        r.size_indicated = true;
        r.length = static_cast<uint8_t>(buf_.size());
        std::copy(buf_.begin(), buf_.end(), r.data.begin());
        return encode_sdo_response(node_, r);
      }
      phase_ = Phase::upload;
      offset_ = 0;
      toggle_ = false;
      r.size_indicated = true;
      r.size = static_cast<uint32_t>(buf_.size());
      return encode_sdo_response(node_, r);
    case SdoKind::segment:
      if (m.upload ? phase_ != Phase::upload : phase_ != Phase::download) {
        return abort_frame(sdo_abort::kBadCommand);
      }
      if (m.toggle != toggle_) return abort_frame(sdo_abort::kToggleBit);
      r.kind = SdoKind::segment;
      r.upload = m.upload;
      r.toggle = toggle_;
      toggle_ = !toggle_;
      if (m.upload) {
        const std::size_t n = std::min<std::size_t>(7, buf_.size() - offset_);
        r.length = static_cast<uint8_t>(n);
        std::copy_n(buf_.begin() + static_cast<std::ptrdiff_t>(offset_), n, r.data.begin());
        offset_ += n;
        r.last = offset_ == buf_.size();
        if (r.last) phase_ = Phase::none;
        return encode_sdo_response(node_, r);
      }
      buf_.insert(buf_.end(), m.data.begin(), m.data.begin() + m.length);
      if (size_ && buf_.size() > *size_) return abort_frame(sdo_abort::kTypeLengthHigh);
      if (m.last) {
        phase_ = Phase::none;
        if (size_ && buf_.size() != *size_) return abort_frame(sdo_abort::kTypeLengthLow);
        if (const uint32_t code = od_->sdo_write(index_, sub_, buf_); code != 0) {
          return abort_frame(code);
        }
      }
      return encode_sdo_response(node_, r);
  }
  return std::nullopt;
}

// ---- Blocking channel
// ----------------------------------------------------------------------------

std::string SdoResult::describe() const {
  std::string s(to_string(status));
  if (status == SdoStatus::aborted_by_server || status == SdoStatus::aborted_by_client) {
    s += ": " + describe_sdo_abort(abort_code);
  }
  if (retries > 0) s += " (after " + std::to_string(retries) + " retry on timeout)";
  return s;
}

SdoResult SdoChannel::upload(uint16_t index, uint8_t sub) {
  SdoClientTransfer t(node_, opt_);
  const CanFrame first = t.start_upload(index, sub, time());
  return run(t, first);
}

SdoResult SdoChannel::download(uint16_t index, uint8_t sub, std::span<const uint8_t> data) {
  SdoClientTransfer t(node_, opt_);
  const CanFrame first = t.start_download(index, sub, data, time());
  return run(t, first);
}

SdoResult SdoChannel::run(SdoClientTransfer& t, CanFrame first) {
  std::optional<CanFrame> out = first;
  while (true) {
    if (out) {
      // A full queue is not a lost frame: the request is sent again on the timeout retry.
      (void)bus_->send(*out);
      out.reset();
    }
    if (t.finished()) break;
    if (pump) pump(time());
    CanFrame f;
    const ReceiveResult r = bus_->receive(f, t.deadline_ns());
    if (r == ReceiveResult::frame) {
      if (f.id == cob_sdo_tx(node_)) {
        out = t.on_frame(f, time());
      } else if (other) {
        other(f);
      }
      if (!out) out = t.on_time(time());  // a busy bus must not hide the deadline
    } else {
      // A receive error is handled like silence: the transfer times out and retries once.
      out = t.on_time(time());
    }
  }
  return SdoResult{t.status(), t.abort_code(), t.retries(), t.data()};
}

std::vector<uint8_t> le_bytes(uint64_t value, std::size_t size) {
  std::vector<uint8_t> v(size);
  for (std::size_t i = 0; i < size && i < 8; ++i) v[i] = static_cast<uint8_t>(value >> (8 * i));
  return v;
}

std::optional<uint64_t> le_value(std::span<const uint8_t> bytes) {
  if (bytes.size() > 8) return std::nullopt;
  uint64_t v = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i) v |= static_cast<uint64_t>(bytes[i]) << (8 * i);
  return v;
}

}  // namespace rigdrive::hal
