// What one control period of bus work costs in user space (the 1 ms period is the budget):
// the codec alone, a FakeBus send+receive, and the emulated nodes answering a SYNC.
#include <benchmark/benchmark.h>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"

namespace {

namespace hal = rigdrive::hal;

// The four sensor TPDOs of one period, their values moving with k.
std::array<hal::CanFrame, 4> period_frames(const hal::NodeIds& ids, int32_t k) {
  return {hal::encode(hal::DriveTpdo1{0x0237, k}, ids), hal::encode(hal::DriveTpdo2{k, 100}, ids),
          hal::encode(hal::EncoderTpdo{k, -k}, ids),
          hal::encode(hal::DisplacementTpdo{k, k / 2}, ids)};
}

// Encode the four sensor TPDOs of one period and decode them again.
void BM_CodecPeriod(benchmark::State& state) {
  const hal::NodeIds ids;
  hal::Codec codec(ids);
  int32_t k = 0;
  for (auto _ : state) {
    const std::array<hal::CanFrame, 4> f = period_frames(ids, k);
    for (const auto& fr : f) {
      hal::Message m;
      benchmark::DoNotOptimize(codec.decode(fr, m));
      benchmark::DoNotOptimize(m);
    }
    ++k;
  }
  state.SetItemsProcessed(state.iterations() * 4);
}
BENCHMARK(BM_CodecPeriod);

// What the master did with those frames before the signal map: the fixed codec's decode, then each
// driver's scaling into SI (the like-for-like baseline of BM_SignalTablePeriod).
void BM_CodecAndScalePeriod(benchmark::State& state) {
  const hal::NodeIds ids;
  hal::Codec codec(ids);
  int32_t k = 0;
  for (auto _ : state) {
    const std::array<hal::CanFrame, 4> f = period_frames(ids, k);
    double si = 0.0;
    for (const auto& fr : f) {
      hal::Message m;
      benchmark::DoNotOptimize(codec.decode(fr, m));
      namespace sc = hal::scaling;
      if (const auto* a = std::get_if<hal::DriveTpdo1>(&m)) {
        si += a->statusword + sc::counts_to_rad(a->position_counts);
      } else if (const auto* b = std::get_if<hal::DriveTpdo2>(&m)) {
        si += sc::counts_per_s_to_radps(b->velocity_counts_per_s) +
              sc::permille_to_torque_nm(b->torque_permille);
      } else if (const auto* e = std::get_if<hal::EncoderTpdo>(&m)) {
        si += sc::counts_to_rad(e->position_counts) +
              sc::counts_per_s_to_radps(e->velocity_counts_per_s);
      } else if (const auto* d = std::get_if<hal::DisplacementTpdo>(&m)) {
        si += sc::nm_to_metres(d->x_nm) + sc::nm_to_metres(d->y_nm);
      }
    }
    benchmark::DoNotOptimize(si);
    ++k;
  }
  state.SetItemsProcessed(state.iterations() * 4);
}
BENCHMARK(BM_CodecAndScalePeriod);

// The same four frames through the signal map's table (what hal::Master decodes with since the
// map): find the slot, unpack, scale to SI. Issue 23 asks it within 10 % of BM_CodecPeriod.
void BM_SignalTablePeriod(benchmark::State& state) {
  const hal::NodeIds ids;
  const hal::SignalTable table = hal::rigdrive_signal_table(ids);
  int32_t k = 0;
  for (auto _ : state) {
    const std::array<hal::CanFrame, 4> f = period_frames(ids, k);
    for (const auto& fr : f) {
      std::array<int64_t, hal::kSignalCount> counts{};
      const int n = table.rx_slot(fr.id);
      benchmark::DoNotOptimize(table.unpack(static_cast<std::size_t>(n), fr, counts));
      const hal::PdoSlot& slot = table.rx(static_cast<std::size_t>(n));
      double si = 0.0;
      for (uint8_t i = 0; i < slot.count; ++i)
        si += table.to_si(slot.fields[i].signal, counts[hal::index(slot.fields[i].signal)]);
      benchmark::DoNotOptimize(si);
    }
    ++k;
  }
  state.SetItemsProcessed(state.iterations() * 4);
}
BENCHMARK(BM_SignalTablePeriod);

void BM_FakeBusSendReceive(benchmark::State& state) {
  hal::FakeBus bus;
  auto& a = bus.add_endpoint();
  auto& b = bus.add_endpoint();
  const hal::CanFrame f = hal::encode(hal::SyncMessage{1});
  hal::CanFrame out;
  for (auto _ : state) {
    a.send(f);
    benchmark::DoNotOptimize(b.receive(out, 0));
  }
}
BENCHMARK(BM_FakeBusSendReceive);

// The simulator side of one period: SYNC in, four TPDOs out (quantisation, no noise), plus the
// master draining them.
void BM_NodesAnswerSync(benchmark::State& state) {
  hal::FakeBus bus;
  auto& sim = bus.add_endpoint();
  auto& master = bus.add_endpoint();
  rigdrive::plant::nodes::RigNodes nodes({}, sim);
  nodes.power_on(0);
  master.send(hal::encode(hal::NmtMessage{hal::NmtCommand::start, 0}));
  hal::CanFrame f;
  while (sim.receive(f, 0) == hal::ReceiveResult::frame) nodes.on_frame(f, 0);
  while (master.receive(f, 0) == hal::ReceiveResult::frame) {
  }
  rigdrive::plant::nodes::PlantSample s{0.1, 0.5, 0.2, 0.5, 0.019, 0.001};
  for (auto _ : state) {
    master.send(hal::encode(hal::SyncMessage{1}));
    sim.receive(f, 0);
    nodes.on_frame(f, 0);
    nodes.answer_sync(s, 0);
    int n = 0;
    while (master.receive(f, 0) == hal::ReceiveResult::frame) ++n;
    benchmark::DoNotOptimize(n);
    s.theta_rad += 1e-3;
  }
}
BENCHMARK(BM_NodesAnswerSync);

}  // namespace
