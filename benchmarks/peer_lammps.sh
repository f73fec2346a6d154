#!/usr/bin/env bash
# The peer: LAMMPS gran/hooke/history in 2-D on our throughput packing, against cem, side by side.
#
#   bash benchmarks/peer_lammps.sh [N] [--quick] [--no-write]      (N defaults to 10000)
#
# 1. installs Debian's lammps package with apt where it can (root, apt-get present);
# 2. exports the settled N packing of benchmarks/throughput.py (same N, positions, sizes,
#    disc masses rho pi r^2) as a LAMMPS data file, with a linear stiffness equal to our secant
#    stiffness (4/3) kn sqrt(2 r*) delta^(1/2) at the packing's median overlap, damping at
#    zeta = 1, mu = 0, the same dt, skin, walls (base and two sides) and gravity;
# 3. in 3 rounds (2 with --quick), runs LAMMPS serial and on 2 MPI ranks (OpenMP threads when
#    the build has the OPENMP package), parsing "Loop time of T on P procs for S steps with N
#    atoms" into particle-steps/s and counting contacts per disc at the first and last step,
#    then ours on the same packing for the same number of steps (peer.py --figures N
#    --reps 1 --steps S): cohesionless and bonded (c = 1e5), exact integration,
#    serial and 2 threads, without the energy booking (output.energy off) and with it;
# 4. prints our particle-steps/s over LAMMPS's, each the best of its rounds, both 2-thread
#    speedups, and contact-steps/s (particle-steps/s x contacts per disc; the two packings
#    hold different numbers of contacts as they run) for both codes.
# The table also goes to the peer_lammps section of benchmarks/RESULTS.md (unless --no-write).
set -euo pipefail

N=10000
QUICK=""
WRITE=1
for arg in "$@"; do
  case "$arg" in
    --quick) QUICK="--quick" ;;
    --no-write) WRITE=0 ;;
    [0-9]*) N="$arg" ;;
    *) echo "usage: $0 [N] [--quick] [--no-write]" >&2; exit 2 ;;
  esac
done

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PY="${PYTHON:-python}"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$HERE/../.numba-cache}"

find_lmp() {
  for b in lmp lmp_serial lmp_stable lmp_mpi; do
    if command -v "$b" >/dev/null 2>&1; then echo "$b"; return 0; fi
  done
  return 1
}

if ! LMP="$(find_lmp)"; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "# installing Debian's lammps package" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq lammps >/dev/null
  fi
  LMP="$(find_lmp)" || { echo "no LAMMPS binary (lmp, lmp_serial, lmp_stable) found" >&2; exit 1; }
fi
LMP_VERSION="$("$LMP" -h | sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - \(.*\)$/\1/p' | head -1)"
HAS_OMP=0
if "$LMP" -h | sed -n '/^Installed packages/,/^List of individual/p' | grep -qw OPENMP; then HAS_OMP=1; fi
echo "# LAMMPS: $(command -v "$LMP") (${LMP_VERSION:-version ?}); OPENMP package: $HAS_OMP" >&2

WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

# -- the packing, exported by peer.py ---------------------------------------------------
INFO="$("$PY" "$HERE/peer.py" $QUICK --export-lammps "$N" "$WORK/packing.data" | tail -1)"
get() { "$PY" -c "import json,sys; print(json.loads(sys.argv[1])['$1'])" "$INFO"; }
WIDTH="$(get width)"; KN="$(get kn)"; KT="$(get kt)"; GN="$(get gamma_n)"; SKIN="$(get skin)"
DT="$(get dt)"
# steps: throughput.py's count for N (short: a frictionless heap keeps flowing at its top, and
# under the paper's law discs sliding round each other end a long run on the overlap guard),
# the same for both codes; REPS rounds (below)
STEPS="$(cd "$HERE" && "$PY" -c "from throughput import steps_for; print(steps_for($N, bool('$QUICK')))" | tail -1)"
REPS="$([ -n "$QUICK" ] && echo 2 || echo 3)"
GT="$("$PY" -c "print(0.5 * $GN)")"

cat >"$WORK/in.peer" <<EOF
# 2-D granular packing of the cem throughput benchmark (cgs units)
units           cgs
dimension       2
atom_style      sphere
boundary        f f p
newton          off
comm_modify     vel yes
read_data       $WORK/packing.data
neighbor        $SKIN bin
neigh_modify    delay 0 every 1 check yes
pair_style      gran/hooke/history $KN $KT $GN $GT 0.0 1
pair_coeff      * *
fix             base all wall/gran hooke/history $KN $KT $GN $GT 0.0 1 yplane 0.0 NULL
fix             sides all wall/gran hooke/history $KN $KT $GN $GT 0.0 1 xplane 0.0 $WIDTH
fix             g all gravity 980.0 vector 0 -1 0
fix             nve all nve/sphere disc
fix             2d all enforce2d
compute         cc all contact/atom
compute         csum all reduce sum c_cc
timestep        $DT
thermo_style    custom step atoms c_csum ke
thermo          $STEPS
run             $STEPS
EOF

run_lmp() {  # label, rep, command...: one run, as a JSON line
  local label="$1" rep="$2"; shift 2
  local out="$WORK/$label.$rep.log"
  "$@" -in "$WORK/in.peer" -log none >"$out" 2>&1 || { cat "$out" >&2; exit 1; }
  # Loop time of T on P procs for S steps with N atoms
  local loop
  loop="$(grep -m1 '^Loop time of' "$out")"
  local t steps atoms
  t="$(echo "$loop" | awk '{print $4}')"
  steps="$(echo "$loop" | awk '{print $9}')"
  atoms="$(echo "$loop" | awk '{print $12}')"
  echo "#   LAMMPS $label, run $rep: loop time $t s" >&2
  # contacts per disc (contact/atom counts each pair twice) at the first and last thermo step
  local c0 c1
  c0="$(awk '/^ *Step /{getline; print $3; exit}' "$out")"
  c1="$(awk '/^ *Step /{f=1; next} /^Loop time/{print last; exit} f{last=$3}' "$out")"
  "$PY" -c "import json; print(json.dumps({'label': '$label', 'loop_s': $t, 'steps': $steps,
    'atoms': $atoms, 'particle_steps': $atoms * $steps / $t,
    'contacts_per_disc': [$c0 / 2 / $atoms, $c1 / 2 / $atoms],
    'cpu': '''$(grep -m1 'CPU use' "$out" || true)'''}))"
}

if [ "$HAS_OMP" = 1 ]; then
  L2KIND="2 OpenMP threads"
else
  L2KIND="2 MPI ranks"
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
fi
# REPS rounds, each LAMMPS serial, LAMMPS on two, then ours (one serial and one 2-thread run of
# each scene): a slow spell of this shared machine hits both codes, and each figure is the best
# of its REPS runs
L1S=""; L2S=""; OURS=""
for rep in $(seq "$REPS"); do
  echo "# round $rep of $REPS: LAMMPS ($STEPS steps), then cem" >&2
  L1S="$L1S$(run_lmp serial "$rep" "$LMP");"
  if [ "$HAS_OMP" = 1 ]; then
    L2S="$L2S$(OMP_NUM_THREADS=2 run_lmp omp2 "$rep" "$LMP" -sf omp -pk omp 2);"
  else
    L2S="$L2S$(run_lmp mpi2 "$rep" mpirun -np 2 --bind-to none "$LMP");"
  fi
  OURS="$OURS$("$PY" "$HERE/peer.py" $QUICK --figures "$N" --reps 1 --steps "$STEPS" | tail -1);"
done

BENCH_DIR="$HERE" "$PY" - "$L1S" "$L2S" "$OURS" "$INFO" "$L2KIND" "$LMP ${LMP_VERSION}" "$WRITE" "$QUICK" "$N" "$REPS" <<'EOF'
import json, os, sys
sys.path.insert(0, os.environ["BENCH_DIR"])
def runs(arg):
    return [json.loads(r) for r in arg.split(";") if r]

l1 = min(runs(sys.argv[1]), key=lambda r: r["loop_s"])
l2 = min(runs(sys.argv[2]), key=lambda r: r["loop_s"])
ours = {}
for r in runs(sys.argv[3]):  # the best of our rounds, figure by figure
    for key, value in r.items():
        if key.endswith(("_1", "_2")) and key in ours:
            if value > ours[key]:
                ours[key] = value
                ours[key + "_contacts_per_disc"] = r[key + "_contacts_per_disc"]
                ours[key + "_contact_steps"] = r[key + "_contact_steps"]
        elif key not in ours:
            ours[key] = value
info = json.loads(sys.argv[4])
l2kind, lmp, write, quick, n = sys.argv[5], sys.argv[6], sys.argv[7] == "1", sys.argv[8], sys.argv[9]
reps = int(sys.argv[10])
from common import machine, machine_line, table, write_section

def cpd(x):
    return f"{x[0]:.3f} -> {x[1]:.3f}"

def lmp_contact_steps(r):  # contacts per disc averaged over the first and last step
    return r["particle_steps"] * 0.5 * (r["contacts_per_disc"][0] + r["contacts_per_disc"][1])

c1_ref, c2_ref = lmp_contact_steps(l1), lmp_contact_steps(l2)
rows = [
    ["LAMMPS gran/hooke/history", "serial", f"{l1['particle_steps']:.3g}", "1 (reference)",
     f"{c1_ref:.3g}", "1 (reference)", cpd(l1["contacts_per_disc"]), ""],
    ["LAMMPS gran/hooke/history", l2kind, f"{l2['particle_steps']:.3g}",
     f"{l2['particle_steps'] / l1['particle_steps']:.2f} x LAMMPS serial", f"{c2_ref:.3g}",
     f"{c2_ref / c1_ref:.2f} x LAMMPS serial",
     cpd(l2["contacts_per_disc"]), f"{l2['particle_steps'] / l1['particle_steps']:.2f}"],
]
for kind, target in (("cohesionless", 1.0), ("bonded", 0.5), ("cohesionless_booked", None),
                     ("bonded_booked", None)):
    s1, s2 = ours[f"{kind}_1"], ours[f"{kind}_2"]
    c = ours[f"{kind}_1_contacts_per_disc"]
    k1, k2 = ours[f"{kind}_1_contact_steps"], ours[f"{kind}_2_contact_steps"]
    ratio = f"{s1 / l1['particle_steps']:.3f}"
    name = kind.replace("_booked", "") + (", energy booked" if kind.endswith("_booked") else "")
    rows.append([f"cem {name} (exact)", "serial", f"{s1:.3g}",
                 f"**{ratio}** (target >= {target})" if target else ratio, f"{k1:.3g}",
                 f"{k1 / c1_ref:.3f}", f"{c:.3f}", ""])
    rows.append([f"cem {name} (exact)", f"2 threads ({ours['layer']})", f"{s2:.3g}",
                 f"{s2 / l2['particle_steps']:.3f} of LAMMPS {l2kind}", f"{k2:.3g}",
                 f"{k2 / c2_ref:.3f} of LAMMPS {l2kind}", f"{c:.3f}",
                 f"{s2 / s1:.2f} (target >= 1.7)"])
text = "\n".join([
    "## Peer: LAMMPS (`benchmarks/peer_lammps.sh`)",
    "",
    f"Command: `bash benchmarks/peer_lammps.sh {n}{' --quick' if quick else ''}`; {lmp}.",
    machine_line(machine()),
    "",
    f"Same packing (N = {int(info['n']):,}, positions after the throughput settle, d = "
    "0.16-0.30 cm, disc masses 2.5 pi r^2), walls (base, two sides), gravity and dt = "
    f"{info['dt']:g} s. LAMMPS: linear kn = {info['kn']:.4g} dyn/cm (our secant stiffness at "
    f"the median overlap), kt = {info['kt']:.4g}, gamma_n = {info['gamma_n']:.4g} 1/s (zeta = 1), "
    f"gamma_t = gamma_n / 2, xmu = 0, skin {info['skin']:.3g} cm, {l1['steps']} steps, the "
    f"best of {reps} runs; its particle-steps/s = N steps / loop time. Ours: `Simulation.advance`, exact integration, "
    "without the energy booking (output.energy off: the work LAMMPS does) and, in the rows "
    "marked so, with it (the default: the dashpots', tension's, slip's and regions' energy), "
    f"one serial and one 2-thread run of {ours['steps']} steps per round from the settled "
    f"state. {reps} rounds, each LAMMPS serial, LAMMPS {l2kind}, then ours; every figure is the "
    "best of its runs. Contacts per disc: element pairs in contact / N (LAMMPS: first -> last "
    "step; ours: at the end of the run); contact-steps/s: contacts x steps / time, the "
    "contacts counted at the start and end of the run and averaged (LAMMPS: pair contacts; "
    "ours: pair and wall contacts).",
    "",
    table(["code", "threads", "particle-steps/s", "ours / LAMMPS", "contact-steps/s",
           "ours / LAMMPS (contact-steps)", "contacts/disc", "2-thread speedup"], rows),
])
print(text)
if write:
    write_section("peer_lammps", text)
EOF
