// The calibration history (figures in docs/performance.md):
//   record(): one typical run (the 30 s magnetometer sample, about 220 KB of recording) in
//             one durable transaction (WAL, synchronous=FULL), into a temporary directory
//   list():   a page of 1000 summaries out of 1000 entries
//   get():    one entry with its recording
//   open:     opening a 1000-entry file, with the quick_check it runs
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"
#include "daemon/storage/history_store.hpp"

namespace {

using namespace shimmercal;
namespace fs = std::filesystem;

calibration::CalibrationRun load_sample(const std::string& name) {
  std::ifstream in(fs::path(SHIMMERCAL_SOURCE_DIR) / "tests" / "data" / ("sample-" + name + ".jsonl"));
  return *formats::read_recording(in);
}

api::HistoryEntry entry_for(const calibration::CalibrationRun& run) {
  api::HistoryEntry e;
  e.run = run;
  e.method = "shimmer";
  e.client = "127.0.0.1:40000";
  e.solution = formats::solution_to_json(*calibration::solve(run, calibration::Method::Shimmer));
  return e;
}

// A fresh directory under the temporary directory (TMPDIR picks the disk), removed at the end.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string p = (fs::temp_directory_path() / "shimmercal-history-bench-XXXXXX").string();
    path = ::mkdtemp(p.data());
  }
  ~TempDir() { fs::remove_all(path); }
};

void BM_RecordRun(benchmark::State& state) {
  TempDir dir;
  auto store = storage::HistoryStore::open(storage::history_path(dir.path.string())).value();
  const auto entry = entry_for(load_sample("mag"));
  const auto bytes = formats::write_recording(entry.run).size();
  for (auto _ : state) {
    auto id = store->record(entry);
    if (!id) state.SkipWithError(id.error().message.c_str());
  }
  state.SetBytesProcessed(int64_t(state.iterations() * bytes));
  state.counters["recording_bytes"] = double(bytes);
}
BENCHMARK(BM_RecordRun)->Unit(benchmark::kMillisecond)->UseRealTime();

// 1000 entries with real solutions; their recordings are short (list never reads them).
void fill(storage::HistoryStore& store, int n) {
  auto run = load_sample("lnaccel");
  auto entry = entry_for(run);
  for (auto& step : entry.run.steps)
    for (auto& series : step.series) {
      if (series.size() > 10) {
        series.t_s.resize(10);
        series.raw.resize(10);
      }
    }
  for (int i = 0; i < n; ++i) (void)store.record(entry);
}

struct Filled {
  TempDir dir;
  std::string path;
  explicit Filled(int n) : path(storage::history_path(dir.path.string())) {
    auto store = storage::HistoryStore::open(path).value();
    fill(*store, n);
  }
};

void BM_ListEntries(benchmark::State& state) {
  Filled filled(int(state.range(0)));
  auto store = storage::HistoryStore::open(filled.path).value();
  api::HistoryQuery q;
  q.limit = int(state.range(0));
  for (auto _ : state) {
    auto page = store->list(q);
    if (!page || page->entries.size() != std::size_t(state.range(0))) state.SkipWithError("short page");
    benchmark::DoNotOptimize(page);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_ListEntries)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_GetWithRecording(benchmark::State& state) {
  TempDir dir;
  auto store = storage::HistoryStore::open(storage::history_path(dir.path.string())).value();
  const auto id = *store->record(entry_for(load_sample("mag")));
  for (auto _ : state) {
    auto r = store->get(id, true);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_GetWithRecording)->Unit(benchmark::kMicrosecond);

void BM_OpenWithQuickCheck(benchmark::State& state) {
  Filled filled(int(state.range(0)));
  for (auto _ : state) {
    auto store = storage::HistoryStore::open(filled.path);
    if (!store) state.SkipWithError(store.error().message.c_str());
  }
  state.counters["file_bytes"] = double(fs::file_size(filled.path));
}
BENCHMARK(BM_OpenWithQuickCheck)->Arg(1000)->Unit(benchmark::kMillisecond);

}  // namespace
BENCHMARK_MAIN();
