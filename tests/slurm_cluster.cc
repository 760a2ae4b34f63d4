#include "tests/slurm_cluster.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

namespace fs = std::filesystem;

namespace mvs2 {
namespace test {

namespace {

// A TCP port nobody listens on now (the kernel's pick for port 0).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  int port = -1;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  ::close(fd);
  return port;
}

std::string Tail(const std::string& path) {
  std::ifstream in(path);
  if (!in) return "(no " + path + ")";
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  std::string tail;
  for (size_t i = lines.size() > 5 ? lines.size() - 5 : 0; i < lines.size(); ++i) tail += "\n  " + lines[i];
  return path + ":" + tail;
}

bool OnPath(const std::string& program) { return RunCommand("command -v " + program + " >/dev/null").exit_code == 0; }

pid_t ReadPid(const std::string& path) {
  std::ifstream in(path);
  long pid = 0;
  in >> pid;
  return pid > 0 ? static_cast<pid_t>(pid) : 0;
}

// SIGTERM, then SIGKILL after 15 s; waits until the process is gone.
void StopProcess(pid_t pid) {
  if (pid <= 0 || ::kill(pid, 0) != 0) return;
  ::kill(pid, SIGTERM);
  const auto start = std::chrono::steady_clock::now();
  while (::kill(pid, 0) == 0) {
    if (std::chrono::steady_clock::now() - start > std::chrono::seconds(15)) ::kill(pid, SIGKILL);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

}  // namespace

bool SlurmCluster::Required() { return std::getenv("MVS2_REQUIRE_SLURM") != nullptr; }

bool SlurmCluster::Start() {
  for (const char* program : {"munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo"}) {
    if (!OnPath(program)) {
      why_ = std::string(program) + " not found: the Slurm tests need Debian's slurm-wlm and munge "
             "(scripts/install_deps.sh)";
      return false;
    }
  }
  char folder[] = "/tmp/mvs2-slurm-XXXXXX";
  if (::mkdtemp(folder) == nullptr) {
    why_ = "cannot create a folder under /tmp for the cluster";
    return false;
  }
  dir_ = folder;
  const std::string& d = dir_;
  for (const char* sub : {"munge", "state", "spool", "log"}) fs::create_directories(d + "/" + sub);
  fs::permissions(d + "/munge", fs::perms::owner_all, fs::perm_options::replace);

  // munged with a fresh key and its own socket.
  const std::string socket = d + "/munge/munge.socket";
  CommandResult key = RunCommand("dd if=/dev/urandom of=" + d + "/munge/munge.key bs=1024 count=1 2>&1 && chmod 600 " +
                                 d + "/munge/munge.key");
  if (key.exit_code != 0) {
    why_ = "cannot write a munge key: " + key.output;
    return false;
  }
  CommandResult munged = RunCommand("munged --force --key-file=" + d + "/munge/munge.key --socket=" + socket +
                                    " --pid-file=" + d + "/munge/munged.pid --log-file=" + d +
                                    "/log/munged.log --seed-file=" + d + "/munge/munged.seed 2>&1");
  if (munged.exit_code != 0) {
    why_ = "munged did not start: " + munged.output + "\n" + Tail(d + "/log/munged.log");
    return false;
  }
  started_ = true;

  const passwd* user = ::getpwuid(::getuid());
  const std::string user_name = user != nullptr ? user->pw_name : "root";
  const int ctld_port = FreePort(), slurmd_port = FreePort();
  const unsigned cpus = std::max(1u, std::thread::hardware_concurrency());
  conf_ = d + "/slurm.conf";
  std::ofstream conf(conf_);
  conf << "ClusterName=mvs2test\n"
       << "SlurmctldHost=localhost\n"
       << "SlurmctldPort=" << ctld_port << "\n"
       << "SlurmdPort=" << slurmd_port << "\n"
       << "SlurmUser=" << user_name << "\nSlurmdUser=" << user_name << "\n"
       << "AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket=" << socket << "\n"
       << "StateSaveLocation=" << d << "/state\n"
       << "SlurmdSpoolDir=" << d << "/spool\n"
       << "SlurmctldPidFile=" << d << "/slurmctld.pid\nSlurmdPidFile=" << d << "/slurmd.pid\n"
       << "SlurmctldLogFile=" << d << "/log/slurmctld.log\nSlurmdLogFile=" << d << "/log/slurmd.log\n"
       << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
       << "JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n"
       << "JobCompType=jobcomp/none\nMpiDefault=none\n"
       << "SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n"
       << "SchedulerParameters=sched_interval=1\n"
       << "ReturnToService=2\nSlurmctldTimeout=30\nSlurmdTimeout=30\nInactiveLimit=0\nMinJobAge=300\n"
       << "KillWait=5\nWaittime=0\n"
       << "NodeName=localhost NodeHostname=localhost NodeAddr=127.0.0.1 CPUs=" << cpus
       << " RealMemory=1000 State=UNKNOWN\n"
       << "PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n";
  conf.close();
  ::setenv("SLURM_CONF", conf_.c_str(), 1);

  CommandResult ctld = RunCommand("slurmctld -f " + conf_ + " -i 2>&1");
  if (ctld.exit_code != 0) {
    why_ = "slurmctld did not start: " + ctld.output + "\n" + Tail(d + "/log/slurmctld.log");
    return false;
  }
  CommandResult slurmd = RunCommand("slurmd -f " + conf_ + " -N localhost 2>&1");
  if (slurmd.exit_code != 0) {
    why_ = "slurmd did not start: " + slurmd.output + "\n" + Tail(d + "/log/slurmd.log");
    return false;
  }
  const auto start = std::chrono::steady_clock::now();
  std::string state;
  while (std::chrono::steady_clock::now() - start < std::chrono::seconds(60)) {
    state = RunCommand("sinfo -h -o %t 2>&1").output;
    if (state.rfind("idle", 0) == 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  why_ = "the node did not become idle in 60 s (sinfo: " + state + ")\n" + Tail(d + "/log/slurmctld.log") + "\n" +
         Tail(d + "/log/slurmd.log");
  return false;
}

void SlurmCluster::Stop() {
  if (!started_) return;
  started_ = false;
  const std::string& d = dir_;
  if (!conf_.empty()) {
    // The jobs' steps outlive slurmd (linuxproc): cancelled and waited for first.
    RunCommand("scancel --quiet --partition=debug >/dev/null 2>&1");
    const auto start = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - start < std::chrono::seconds(30) &&
           !RunCommand("squeue -h -o %i 2>/dev/null").output.empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  // slurmd first (it ends the jobs' steps), then the controller, then munge, each by the pid it wrote.
  StopProcess(ReadPid(d + "/slurmd.pid"));
  StopProcess(ReadPid(d + "/slurmctld.pid"));
  StopProcess(ReadPid(d + "/munge/munged.pid"));
  ::unsetenv("SLURM_CONF");
}

SlurmCluster::~SlurmCluster() {
  Stop();
  if (!dir_.empty() && std::getenv("MVS2_KEEP_TEST_DIRS") == nullptr) {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
}

}  // namespace test
}  // namespace mvs2
