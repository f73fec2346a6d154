"""Column layout of the packed arrays that the contact kernels share.

Kernels are stateless: everything a contact remembers between steps lives in one row of a
``hist`` array (and, for a contact region of more than one interval or a Type 3 region C0,
one row of a ``spill`` array), and everything a step produces for it lives in one row of a
``res`` array. The columns are named here, once.

The rows are as short as the step's work allows, because at N = 1e5 a step streams every row
through the cache: ``hist`` (16 floats) holds all that a step reads and writes for a contact
whose region is one interval, ``res`` (24) what it writes; ``spill`` is read only for the
rarer regions.

Parameter rows (one per pair class; docs/MODEL.md::

    P_KN      kn      [dyn/cm^3]   normal spring constant per unit area
    P_KS      ks      [dyn/cm^3]   shear spring constant per unit area
    P_ZETA_N  zeta_n  [-]          normal damping level, eq. (5)
    P_ZETA_S  zeta_s  [-]          shear damping level, eq. (5)
    P_MU      mu      [-]          friction coefficient, eq. (6)
    P_C       cohesion c [dyn/cm^2] tensile limit, eqs. (6), (7)

History row (per contact, survives neighbour rebuilds)::

    H_A0P..H_B1P  coefficients of u_n(t-dt, x) = A0 + A1 x + A2 x^2 and u_s(t-dt, x) = B0 + B1 x
    H_BPREV       b(t-dt) [cm]: measure of the contact region at the previous step, eq. (5)
    H_ALPHA_I0    alpha_i at contact start [rad];  H_ALPHA_J0 the same for j
    H_N0X, H_N0Y  the anchor: the unit n-axis at contact start, or when last re-anchored [-]
    H_PHI         phi - phi0 at the anchor [rad]: the rotation of the n-axis from its start
                  direction to the anchor (unwrapped: it adds the turns between re-anchors)
    H_SW          s_w [cm]: sliding integral of an element-wall contact (docs/MODEL.md; of
                  a pair, the rotation anchor's shear offset, taken from B0 (0 when off:
                  dynamics.records.fold_rotation)
    H_FLAGS       bit field, FLAG_*
    H_NIII, H_III region III: count of its (lo, hi) label intervals [cm] (at most
                  MAX_INTERVALS), and the first of them

Spill row (per contact, survives neighbour rebuilds; read when H_NIII > 1 or FLAG_HAS_C0)::

    S_III         region III intervals 2..MAX_INTERVALS, flat (lo, hi) pairs [cm]
    S_NC0, S_C0   Type 3 frozen region C0: count and MAX_INTERVALS (lo, hi) intervals [cm],
                  valid when FLAG_HAS_C0 is set

Result row (per contact, rewritten every step)::

    R_FN, R_FS, R_M   F_n [dyn], F_s [dyn], M = M_theta [dyn cm], eq. (10)
    R_MS              M_s = int f_s x dx [dyn cm] (energy-consistent variant)
    R_U               elastic energy int 1/2 kn u_n^2 + 1/2 ks u_s^2 dx [erg/cm]
    R_DISS            the dashpot work booked at this step [erg/cm], over the points whose
                      dashpots act (a capped point's shear dashpot does not: the cap sets f_s)
                      (law.dashpot_work)
    R_WI, R_WT        compressive width |I| and bonded tensile width |II ∩ III| [cm]
    R_WBREAK          width that failed in tension this step, eq. (7) [cm]
    R_WSLIP           width capped by Mohr-Coulomb this step, eq. (6) [cm]
    R_XBREAK          mean label of the points that failed in tension [cm]
    R_B               b = |contact region| [cm]
    R_STATUS          status bits (cem_core.status)
    R_ONSET           1 on the step the contact starts to slip (set by the tally), else 0
    R_NREG            intervals in the new contact region (eq. 9); the law writes the
                      intervals to its scratch row, and the caller stores them as region III
    R_TENSION         elastic energy of the points that failed in tension this step (eq. 7)
                      [erg/cm]
    R_SLIP            work of the capped points' shear forces on their slip this step, eq. (6)
                      [erg/cm]
    R_REGION          elastic energy that left the contact this step with the points that left
                      its region (regions on f, A10), less the energy of the points that
                      entered; all of it when the record ends [erg/cm] (docs/AMBIGUITIES.md C7):
                      the normal springs' at the mean of u(t - dt) and u(t), the shear
                      springs' at u(t - dt) (law.store_result)
    R_QN, R_QNX       int q_n dx [dyn], int q_n x dx [dyn cm] of the dashpot stress
                      q_n = eta_n D_n / dt, for the next step's R_DISS
    R_QS, R_QSX       the same for the shear dashpot stress q_s = eta_s D_s / dt
    R_UN              the normal springs' part of R_U [erg/cm], for the next step's R_REGION
    R_OLD             int 1/2 kn u_n(t)^2 dx over the last step's region (region III) [erg/cm]:
                      written before the law integrates, for this step's R_REGION
"""

MAX_INTERVALS = 8

P_KN, P_KS, P_ZETA_N, P_ZETA_S, P_MU, P_C = 0, 1, 2, 3, 4, 5
N_PARAMS = 6

H_A0P, H_A1P, H_A2P, H_B0P, H_B1P = 0, 1, 2, 3, 4
H_BPREV = 5
H_ALPHA_I0, H_ALPHA_J0, H_N0X, H_N0Y, H_PHI = 6, 7, 8, 9, 10
H_SW = 11
H_FLAGS = 12
H_NIII = 13
H_III = 14
N_HIST = H_III + 2  # 16: two cache lines per row

S_III = 0
S_NC0 = S_III + 2 * (MAX_INTERVALS - 1)
S_C0 = S_NC0 + 1
N_SPILL = S_C0 + 2 * MAX_INTERVALS + 1  # 32: whole cache lines per row

FLAG_ACTIVE = 1
FLAG_HAS_C0 = 2
FLAG_SLIPPING = 4
FLAG_IDLE = 8  # an idle pair row whose result and force rows hold the zeros it last wrote

R_FN, R_FS, R_M, R_MS, R_U, R_DISS = 0, 1, 2, 3, 4, 5
R_WI, R_WT, R_WBREAK, R_WSLIP, R_XBREAK, R_B = 6, 7, 8, 9, 10, 11
R_STATUS = 12
R_ONSET = 13
R_NREG = 14
R_TENSION, R_SLIP, R_REGION = 15, 16, 17
R_QN, R_QNX, R_QS, R_QSX = 18, 19, 20, 21
R_UN, R_OLD = 22, 23
N_RES = 24  # three cache lines per row

# Force/torque row of a contact in the global frame, gathered onto its two elements.
C_FX, C_FY, C_TI, C_TJ = 0, 1, 2, 3
N_FC = 4

VARIANT_PAPER = 0
VARIANT_CONSISTENT = 1
