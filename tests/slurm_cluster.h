// A one-node Slurm cluster on this machine for tests (Debian's slurm-wlm and munge): munged, slurmctld and slurmd
// on localhost, their ports free ones picked at start, their keys, state, spool, logs and pid files in a folder of
// their own (removed by the destructor unless MVS2_KEEP_TEST_DIRS is set), ProctrackType=proctrack/linuxproc and TaskPlugin=task/none (no cgroups needed). Start() exports
// SLURM_CONF, so sbatch, squeue and scancel run by the test (and the jobs, which inherit it) use this cluster;
// Stop() (and the destructor) cancels its jobs and stops exactly the daemons it started, by their pids.
#pragma once

#include <string>

#include "tests/test_util.h"

namespace mvs2 {
namespace test {

class SlurmCluster {
 public:
  SlurmCluster() = default;
  ~SlurmCluster();
  SlurmCluster(const SlurmCluster&) = delete;
  SlurmCluster& operator=(const SlurmCluster&) = delete;

  // Starts the daemons and waits until the node is idle. False when the programs are missing or a daemon does
  // not come up; why() then says which (with the end of its log).
  bool Start();
  void Stop();
  const std::string& why() const { return why_; }
  const std::string& conf() const { return conf_; }
  const std::string& dir() const { return dir_; }

  // Tests that need a cluster call this first: skips with why(), or fails where MVS2_REQUIRE_SLURM is set (CI).
  static bool Required();

 private:
  // Its own short folder, /tmp/mvs2-slurm-XXXXXX: slurmd's step sockets in the spool must stay under 108 bytes.
  std::string dir_;
  std::string conf_;
  std::string why_;
  bool started_ = false;
};

}  // namespace test
}  // namespace mvs2
