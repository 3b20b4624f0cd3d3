"""Figures the project compares with, each with its source, in one place.

- The paper: "Modeling and Temperature Control of Retinal Laser Therapy"
  (its Table 1 band, Eq. 4 correlation, the simulated sites of Fig. 8 and the
  experiments of Table 2).
- An independent reproduction of the paper's controller, in noise-free
  simulation with the timing convention of the paper's identified model
  (the mean of the 3 OA samples of the last millisecond, the command applied
  at once): the figures the engine's own simulation is tested against
  (docs/engine.md).
"""

from __future__ import annotations

# Paper, Fig. 8: the simulated sites (tau_ms, kappa degC/mW, aim degC).
FIG8_SITES = ((22.0, 0.837, 30.0), (20.0, 0.553, 40.0), (15.0, 0.416, 50.0))

# Paper, Table 2: 122 experiments, mean and std.
TABLE2 = {
    "t_rise_ms": (31.82, 6.71),
    "t_ratio_pct": (102.17, 0.90),
    "overshoot_pct": (9.41, 2.69),
    "m_fit_pct": (5.32, 1.88),
}

# Paper, Table 1 (BJ fits of 528 data sets): (min, max, mean, std) of BFR %, tau ms, kappa degC/mW.
TABLE1 = {"bfr": (84.19, 95.65, 91.76, 1.91), "tau_ms": (7.27, 77.65, 23.94, 13.81), "kappa": (0.33, 1.86, 0.77, 0.24)}
TABLE1_SETS = 528
# ... the band it spans, and Eq. 4: kappa = 17.33 tau[s] + 0.36 +- 0.2.
TAU_BAND_MS = TABLE1["tau_ms"][:2]
KAPPA_BAND_C_PER_MW = TABLE1["kappa"][:2]
CORRELATION = {"slope_c_per_mw_s": 17.33, "intercept_c_per_mw": 0.36, "band_c_per_mw": 0.2}

# Paper, Sec. 3: the robust PID, Kp in mW/degC, Ti and Td in minutes as the paper gives them.
PID_KP_MW_PER_C = 2.0673
PID_TI_MIN = 9.1690e-5
PID_TD_MIN = -8.3629e-6
TABLE2_EXPERIMENTS = 122
# Paper, Sec. 3: the shaping filters of the H-infinity design (Fig. 7), descending powers of z (num, den):
# W_S = (0.0975 z + 0.0775) / (z - 0.9998), W_K = (2.6224 z - 2.0364) / (z + 0.9534), and the reference
# prefilter W_R = (0.0089 z + 0.0083) / (z^2 - 1.7770 z + 0.7943), which the engine runs
# (C++ EngineConfig::Paper() has the same: tests/python/test_paper_figures.py).
WS_NUM, WS_DEN = (0.0975, 0.0775), (1.0, -0.9998)
WK_NUM, WK_DEN = (2.6224, -2.0364), (1.0, 0.9534)
PREFILTER_NUM = (0.0089, 0.0083)
PREFILTER_DEN = (1.0, -1.7770, 0.7943)
# Paper, Sec. 3: the sample time of the design and the loop, s, and the laser's power limit P_Lim, mW.
TS_S = 1e-3
POWER_MAX_MW = 120.0

# Independent reproduction, the paper's PID with W_R, true temperature, per
# aim of the Fig. 8 sites: (rise ms, M %, T_ratio %).
REPRODUCTION_PID = {30.0: (27.8, 4.9, 100.3), 40.0: (31.3, 7.6, 100.5), 50.0: (34.1, 6.0, 100.4)}
# ... without the prefilter W_R: (rise ms, M %).
REPRODUCTION_PID_NO_PREFILTER = {30.0: (12.1, 8.2), 40.0: (16.0, 10.6), 50.0: (18.0, 8.3)}
# ... over the band: the worst rise and where, the worst M and where (tau_ms, kappa, aim).
REPRODUCTION_WORST_RISE = (45.5, (7.3, 0.33))
REPRODUCTION_WORST_OVERSHOOT = (22.5, (77.6, 1.51, 50.0))
