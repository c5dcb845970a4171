#pragma once
#include "common/dds_mcap.hpp"
#include "common/dds_process.hpp"
#include "common/records.hpp"

namespace ncs {

// What ncs-record knows of the run besides the CSV rows (which its nodes stream to disk):
// per loop the channel counters, process reports, rejections and losses, and the progress.
// Kept in <out>/progress.json ("loops": simulated time per loop, "meta": RunMeta), rewritten
// atomically at most 4x/s and at the end ("final": true), so that ncs-summarize can rebuild the
// summary of a run whose recorder was killed.
class RunCollector {
 public:
  RunCollector(std::string out_dir, double duration) : out_dir_(std::move(out_dir)), duration_(duration) {}
  void set_mode(const std::string& mode);
  // A node's latest metadata and simulated time; writes progress.json when due (or `force`).
  void update(const LoopMeta& meta, double t, bool force = false);
  // The final progress.json; returns the run's metadata.
  RunMeta finish(double wall_seconds);
  const std::string& out_dir() const { return out_dir_; }
  // recording.format mcap or both: the MCAP fragment of the topics this recorder observes.
  std::unique_ptr<dds::McapSink> mcap;

 private:
  void write_locked(bool final);
  std::string out_dir_;
  double duration_;
  std::mutex mutex_;
  RunMeta meta_;
  std::map<std::string, double> progress_;
  std::int64_t last_write_ns_{0};
};

std::unique_ptr<Node> make_recorder_node(ProcessContext& ctx, const LoopConfig& loop, RunCollector& collector);

}  // namespace ncs
