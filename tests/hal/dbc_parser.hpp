// A small, independent DBC reader for the tests: BO_/SG_ lines (with simple multiplexing: one
// multiplexor "M", signals "m<value>") and VAL_ tables, Intel and Motorola byte order, signed and
// unsigned. It shares no code with the codec on purpose, so a
// test that decodes the codec's frames with it checks the codec against hal/rig.dbc.
#pragma once

#include <array>
#include <cstdint>
#include <fstream>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace rigdrive::test {

struct DbcSignal {
  std::string name;
  int start_bit = 0;
  int length = 0;
  bool little_endian = true;
  bool is_signed = false;
  double factor = 1.0;
  double offset = 0.0;
  double min = 0.0;
  double max = 0.0;
  std::string unit;
  std::map<int64_t, std::string> values;  // VAL_ table
  bool multiplexor = false;               // "M"
  int64_t mux_value = -1;                 // "m<value>": present only when the multiplexor says so

  int64_t raw(const std::array<uint8_t, 8>& data) const {
    uint64_t u = 0;
    if (little_endian) {
      for (int i = 0; i < length; ++i) {
        const int bit = start_bit + i;
        if ((data[bit / 8] >> (bit % 8)) & 1u) u |= uint64_t{1} << i;
      }
    } else {
      // Motorola: start bit is the MSB; walk towards the LSB in "sawtooth" bit order.
      int bit = start_bit;
      for (int i = 0; i < length; ++i) {
        u = (u << 1) | ((data[bit / 8] >> (bit % 8)) & 1u);
        bit = (bit % 8 == 0) ? bit + 15 : bit - 1;
      }
    }
    if (is_signed && length < 64 && (u >> (length - 1)) & 1u) {
      u |= ~uint64_t{0} << length;
    }
    return static_cast<int64_t>(u);
  }
  double physical(const std::array<uint8_t, 8>& data) const {
    return static_cast<double>(raw(data)) * factor + offset;
  }
  // Bytes (0-based) the signal occupies, for the DLC check.
  int last_byte() const {
    return little_endian ? (start_bit + length - 1) / 8 : start_bit / 8 + (length - 1) / 8;
  }
};

struct DbcMessage {
  uint32_t id = 0;
  std::string name;
  int dlc = 0;
  std::string sender;
  std::vector<DbcSignal> signals;
  const DbcSignal* signal(const std::string& n) const {
    for (const auto& s : signals) {
      if (s.name == n) return &s;
    }
    return nullptr;
  }
  const DbcSignal* multiplexor() const {
    for (const auto& s : signals) {
      if (s.multiplexor) return &s;
    }
    return nullptr;
  }
  // The signals a frame carries: the plain ones, the multiplexor and those it selects.
  std::vector<const DbcSignal*> present(const std::array<uint8_t, 8>& data) const {
    const DbcSignal* mux = multiplexor();
    const int64_t sel = mux ? mux->raw(data) : -1;
    std::vector<const DbcSignal*> out;
    for (const auto& s : signals) {
      if (s.mux_value < 0 || s.mux_value == sel) out.push_back(&s);
    }
    return out;
  }
};

struct Dbc {
  std::map<uint32_t, DbcMessage> messages;
  std::vector<std::string> errors;  // lines that looked like BO_/SG_ but did not parse

  static Dbc load(const std::string& path) {
    Dbc dbc;
    std::ifstream in(path);
    if (!in) {
      dbc.errors.push_back("cannot open " + path);
      return dbc;
    }
    static const std::regex bo(R"(^BO_\s+(\d+)\s+(\w+)\s*:\s*(\d+)\s+(\w+)\s*$)");
    static const std::regex sg(
        R"(^\s+SG_\s+(\w+)\s*(M|m\d+)?\s*:\s*(\d+)\|(\d+)@([01])([+-])\s*\(([^,]+),([^)]+)\)\s*\[([^|]+)\|([^\]]+)\]\s*\"([^\"]*)\"\s*(.*)$)");
    static const std::regex val(R"(^VAL_\s+(\d+)\s+(\w+)\s+(.*);\s*$)");
    std::string line;
    DbcMessage* current = nullptr;
    while (std::getline(in, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      std::smatch m;
      if (line.rfind("BO_ ", 0) == 0) {
        if (!std::regex_match(line, m, bo)) {
          dbc.errors.push_back(line);
          current = nullptr;
          continue;
        }
        DbcMessage msg;
        msg.id = static_cast<uint32_t>(std::stoul(m[1]));
        msg.name = m[2];
        msg.dlc = std::stoi(m[3]);
        msg.sender = m[4];
        current = &(dbc.messages[msg.id] = msg);
      } else if (line.find("SG_ ") != std::string::npos && line.rfind(" SG_", 0) == 0) {
        if (!current || !std::regex_match(line, m, sg)) {
          dbc.errors.push_back(line);
          continue;
        }
        DbcSignal s;
        s.name = m[1];
        const std::string mux = m[2];
        s.multiplexor = mux == "M";
        if (mux.size() > 1) s.mux_value = std::stoll(mux.substr(1));
        s.start_bit = std::stoi(m[3]);
        s.length = std::stoi(m[4]);
        s.little_endian = m[5] == "1";
        s.is_signed = m[6] == "-";
        s.factor = std::stod(m[7]);
        s.offset = std::stod(m[8]);
        s.min = std::stod(m[9]);
        s.max = std::stod(m[10]);
        s.unit = m[11];
        current->signals.push_back(s);
      } else if (line.rfind("VAL_ ", 0) == 0) {
        if (!std::regex_match(line, m, val)) {
          dbc.errors.push_back(line);
          continue;
        }
        auto it = dbc.messages.find(static_cast<uint32_t>(std::stoul(m[1])));
        if (it == dbc.messages.end()) {
          dbc.errors.push_back(line);
          continue;
        }
        DbcSignal* sig = nullptr;
        for (auto& s : it->second.signals) {
          if (s.name == m[2]) sig = &s;
        }
        if (!sig) {
          dbc.errors.push_back(line);
          continue;
        }
        static const std::regex pair(R"((-?\d+)\s+\"([^\"]*)\")");
        const std::string rest = m[3];
        for (std::sregex_iterator p(rest.begin(), rest.end(), pair), e; p != e; ++p) {
          sig->values[std::stoll((*p)[1])] = (*p)[2];
        }
      } else if (!line.empty() && line[0] != ' ' && line[0] != '\t') {
        current = nullptr;
      }
    }
    return dbc;
  }
};

}  // namespace rigdrive::test
