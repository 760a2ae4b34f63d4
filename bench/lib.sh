# Shell helpers shared by the bench/run_*.sh scripts (sourced, not run).

# One line naming this machine, for the benchmark tables.
machine_description() {
  echo "$(nproc)-core $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'), $(. /etc/os-release && echo "$PRETTY_NAME")"
}

# The Middlebury scene NAME (temple or dino) of the shared data DATA: sets scene_dir, scene_par (its exact
# cameras, *_par.txt) and scene_bbox (the published bounding box, "xmin ymin zmin xmax ymax zmax"). Returns 1
# for any other name.
middlebury_scene() {  # NAME DATA
  case "$1" in
    temple) scene_dir="$2/templeSparseRing"; scene_par="templeSR_par.txt"
            scene_bbox="-0.073568 0.021728 -0.012445 0.028855 0.181892 0.062736" ;;
    dino) scene_dir="$2/dinoSparseRing"; scene_par="dinoSR_par.txt"
          scene_bbox="-0.061897 -0.018874 -0.057845 0.010897 0.068227 0.015495" ;;
    *) return 1 ;;
  esac
}

# A duration as the pipeline writes it ("53.2 s", "1 min 34 s", "1 h 02 min") -> seconds.
seconds_of() {  # DURATION
  awk '{ s = 0; for (i = 1; i < NF; i++) { if ($(i+1) == "h") s += 3600 * $i; else if ($(i+1) == "min") s += 60 * $i;
         else if ($(i+1) == "s") s += $i } printf "%.2f", s }' <<< "$1"
}

# The time of a stage in an mvs2-pipeline summary ("53.2 s", "1 min 34 s").
stage_time() {  # LOG STAGE
  awk -v s="$2" '$1 == s && ($2 == "ran" || $2 == "skipped") {
    line = $0; sub(/^ *[a-z]+ +(ran|skipped) +/, "", line); split(line, parts, "  "); print parts[1]; exit }' "$1"
}

# Replaces the section of markdown file DOCS that starts with the line HEADING (up to the next "## " heading)
# by SECTION, or appends SECTION when there is none. The file is replaced in one rename.
replace_docs_section() {  # DOCS HEADING SECTION
  local docs="$1" heading="$2" tmp
  tmp="$(mktemp "$(dirname "$docs")/.section.XXXXXX")"
  printf '%s\n' "$3" > "$tmp.section"
  awk -v heading="$heading" -v file="$tmp.section" '
    BEGIN { while ((getline line < file) > 0) section = section line "\n" }
    $0 == heading { printf "%s", section; skip = 1; done = 1; next }
    skip && /^## / { skip = 0; print "" }
    !skip { print }
    END { if (!done) printf "\n%s", section }' "$docs" > "$tmp"
  chmod --reference="$docs" "$tmp"
  mv "$tmp" "$docs"
  rm -f "$tmp.section"
}

# A one-node Slurm cluster in DIR (munged, slurmctld, slurmd on localhost, free ports, linuxproc, no cgroups), as
# tests/slurm_cluster.h starts it for the tests; exports SLURM_CONF. DIR must be short (slurmd's sockets live in
# its spool: under 108 bytes). stop_slurm_cluster stops the daemons by their pid files.
start_slurm_cluster() {  # DIR
  local d="$1" port1 port2 user cpus i
  mkdir -p "$d/munge" "$d/state" "$d/spool" "$d/log"
  chmod 700 "$d/munge"
  dd if=/dev/urandom of="$d/munge/munge.key" bs=1024 count=1 2>/dev/null
  chmod 600 "$d/munge/munge.key"
  munged --force --key-file="$d/munge/munge.key" --socket="$d/munge/munge.socket" --pid-file="$d/munge/munged.pid" \
    --log-file="$d/log/munged.log" --seed-file="$d/munge/munged.seed"
  read -r port1 port2 < <(python3 -c 'import socket
s=[socket.socket() for _ in range(2)]
[x.bind(("127.0.0.1",0)) for x in s]
print(*[x.getsockname()[1] for x in s])')
  user="$(id -un)"
  cpus="$(nproc)"
  cat > "$d/slurm.conf" <<CONF
ClusterName=mvs2bench
SlurmctldHost=localhost
SlurmctldPort=$port1
SlurmdPort=$port2
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/munge.socket
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/slurmctld.pid
SlurmdPidFile=$d/slurmd.pid
SlurmctldLogFile=$d/log/slurmctld.log
SlurmdLogFile=$d/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerParameters=sched_interval=1
ReturnToService=2
MinJobAge=300
NodeName=localhost NodeHostname=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$d/slurm.conf"
  slurmctld -f "$SLURM_CONF" -i
  slurmd -f "$SLURM_CONF" -N localhost
  for i in $(seq 1 300); do
    [ "$(sinfo -h -o %t 2>/dev/null)" = idle ] && return 0
    sleep 0.2
  done
  echo "start_slurm_cluster: the node did not become idle; see $d/log" >&2
  return 1
}

stop_slurm_cluster() {  # DIR
  local d="$1" f pid
  scancel --quiet --partition=debug 2>/dev/null || true
  for f in "$d/slurmd.pid" "$d/slurmctld.pid" "$d/munge/munged.pid"; do
    pid="$(cat "$f" 2>/dev/null || true)"
    [ -n "$pid" ] || continue
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  done
}
