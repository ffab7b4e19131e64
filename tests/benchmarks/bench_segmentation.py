"""Segmentation accuracy on processed and true TCP of synthetic sessions.

Run: ``python tests/benchmarks/bench_segmentation.py [--jobs N] [--duration S] [SEED ...]``
(default 0-15, 30 s, default world; ``--jobs 2`` runs the seeds in two processes). Each session is
processed as ``armcap demo`` does (true calibration and clock offset); per seed it prints
the reaches found, missed and extra and the boundary errors (ms), then per TCP the median,
p90 and worst boundary error, the count of boundaries beyond 50 ms, and whether the
issue's target ("every true segment is found, with start and end within 50 ms, and
nothing else") is MET. The TCPs: the processed one segmented with per-frame noise from the
``/fused/joints`` Leap flags (``tcp_sigma_m``) and fitted jointly with the fused elbow,
wrist and hand in the body frame (``arm_points_in_body``) and the TCP's orientation
(``tcp_axis_points_m``), then refined in joint space on the arm's angles
(``arm_joint_angles``), as ``armcap dataset segment`` does (``processed``); the same
without the joint-space refinement (``processed-points``), and also without the
orientation (``processed-arm``); the TCP alone with its Leap-flag noise
(``processed-tcp``); the same without it (``processed-uniform``); the true one; and the
true one plus white Gaussian noise of 1 mm RMS (3-D) per frame (``true+1mm``, uniform
weights), the floor that noise alone sets for the default fit (not for every fit: see
``true+1mm-change``): a slow reach leaves rest with its position growing like
``(t - t0)³``, so a millimetre of error hides tens of milliseconds of its start or end; and the
floor of the CLI's joint fit (``true-arm+white``): the true TCP, elbow, wrist, hand and TCP
axes, each with white Gaussian noise of the RMS error (3-D) that its processed counterpart
has in that seed, fitted jointly with uniform weights; and two rows with the path prior on
the change of the path's bend instead of its bend (``segment_path_prior = "bend_change"``):
the CLI's fit (``processed-change``) and the true TCP plus 1 mm (``true+1mm-change``).
Last, how the ``processed`` row's boundary errors compare with their standard errors
(``MotionSegment.start_sigma_s``, ``end_sigma_s``).

How the method of ``armcap.processing._segmentation`` was chosen, and what was tried
-------------------------------------------------------------------------------------

(Moved here from that module's docstring on 2026-12-13; "above" means its description
of the method, "today" the day each sentence was written. The README's account, until it
was cut to the method and today's numbers on 2026-12-14, told the same history seed by
seed: ``git show 722ec26:README.md``, section "Curating datasets".)

Measured (``tests/benchmarks/bench_segmentation.py``, synthetic 30 s sessions). Seeds
0-31 were used to choose the method; 32-63, first run on 2026-12-12, showed failures the
first 32 had not (3 false motions, 1 missed reach, boundaries up to 1178 ms off) and led
to the noise test, the minimum-jerk first guess, the cut of start-up noise and the lower
thresholds; 64-95 were fresh then (before the last two, with the noise test at 6: 4
missed, 16 beyond 50 ms, worst 101 ms). Today, seeds 0-95 (1248 reaches, 2496
boundaries): on the true TCP every reach and nothing else, worst boundary 6.3 ms; on the
processed TCP, fitted as ``armcap dataset segment`` does, every reach and nothing else
(seed 69's reach, whose end falls inside a 0.47 s gap of the TCP, was missed until its
end position was taken from the rest beyond the gap; now 4 and 13 ms off), median 7.5
ms, p90 22 ms, 20 boundaries beyond 50 ms, worst 112 ms (a Kinect-only reach); with the
body frame ``"trunk_pose"`` (the default since 2026-12-13, its rotation error about half
of ``"trunk_fit"``'s) median 6.4 ms, p90 19.5 ms, still 20 beyond 50 ms, worst 114 ms
(the TCP alone, Leap-flag weights: 78 -> 55 beyond 50 ms). The 50 ms
target is not met on processed data. Noise alone sets a floor there for this fit: the
true TCP plus white noise of 1 mm RMS (3-D) per frame, fitted alone, gives 47 boundaries
beyond 50 ms on the same seeds (worst 373 ms, median 4.9 ms; the benchmark's
``true+1mm`` row), more than the processed TCP's 20 with its 2-3 mm error, which the
joint fit of the arm points and axes makes up for. It is not a floor for every fit: a
prior on the change of the path's bend instead of its bend (``segment_path_prior =
"bend_change"``, ``∫|g'''|²``, which leaves an evenly bent path free, as a joint-space
reach's nearly is, and so pins its ends without a loose prior) gives 1 beyond 50 ms on
the same noise (worst 52 ms, median 4.2 ms; ``true+1mm-change``; 19 against 89 with 2
mm). On the processed sessions it is much worse, 90 beyond 50 ms and 4 reaches missed
(``processed-change``): their errors are partly slow, and a free even bend follows a slow
drift into a reach's start or end (the processed TCP alone, seeds 0-47, with only the
part of its error slower than 0.5 s: 112 beyond 50 ms against 22 with the bend prior;
with only the faster part: 8 against 22). The joint fit's own floor (the benchmark's
``true-arm+white`` row,
2026-12-13: the true TCP, elbow, wrist, hand and TCP axes, each with white noise of the RMS
error its processed counterpart has in that seed, uniform weights; with ``"trunk_fit"``):
31 beyond 50 ms
(worst 96 ms, median 8.0 ms): the processed errors cost no more than white noise of
their size (the processed row's per-frame ``sigma_m``, which this row has not, is the
likely reason it does better). With fixed white noise on seeds
0-47 (TCP and axes 2.5 mm, elbow 5, wrist and hand 3 mm RMS): 11 beyond 50 ms (worst 81
ms); half of it 2 (worst 58 ms), a quarter 0 (worst 36 ms). The target needs tracking
errors of about a quarter of today's (~0.6 mm at the TCP), or a fit that is as good on
white noise as ``"bend_change"`` and also models the slow errors; neither the bend prior
nor the bend-change prior is that fit. Also tried on 2026-12-13 and dropped (seeds 0-95,
the CLI's fit, against 20 beyond 50 ms): each Leap-seen frame's ``sigma`` grown with the
Leap's hand confidence as the smoother's is, 19; the posterior mean (or median) of the
start and end under the fit's cost instead of its minimum, 17 on seeds 32-95 against 17;
the true body frame instead of the estimated one, 17 (with ``"bend_change"``, seeds 0-47:
34 against 34); the bend and bend-change priors mixed (seeds 0-47, against 7: bend 0.6 and
change 2, 6, and 10-26 for looser bends); ``"bend_change"`` on the raw Leap samples
(110 Hz, white noise) instead of the smoothed TCP where the Leap saw the hand (seeds 0-47,
against 7: the TCP alone 10; with the raw axes, palm and wrist and the fused elbow, 12
and 2 reaches missed; 6 s of CPU per session): the Leap's own noise, about 1.5 mm per
frame, is then what limits it; ``"bend_change"`` with a prior on each end's tangent along
the chord (``(g'(0) - chord)·û`` and ``(g'(1) - chord)·û`` against 0.15-1 path lengths,
so that an end cannot stall; seeds 0-47, against 7 for the CLI's fit and 0 and 24 for
the two priors on 1 mm of white noise): at 0.25, 8 and 25; at 0.15, 15 and 39; at 0.5
(seeds 0-15), 5 against 0 and 3 against 0. The true TCP's ends do not lie along the chord
(its along-chord tangent is 0.17-1.56 path lengths, 1st to 99th percentile, seeds 0-11),
so holding them there costs what freeing the bend gained. The raw Kinect joints (in the
estimated body frame) instead of the smoothed ones where only the Kinect saw the hand
(seeds 0-47, against 7): 14 with the bend prior (8 of the 72 Kinect-only boundaries,
against 5; their RMS error 58 ms against 25), 50 with ``"bend_change"``.

The history on seeds 0-15 and 16-31 (median / p90 / worst, count
beyond 50 ms; the first six rows at the former trunk process noise 0.001, the last four
at 1e-4, ``process_noise_torso``, all before the changes of 2026-12-12's second half):

==================================  ======================  ===========================
TCP (processed), median/p90/worst   seeds 0-15, > 50 ms     seeds 16-31, > 50 ms
==================================  ======================  ===========================
uniform weights                     10.7 / 40 / 402 ms, 28  10.6 / 30 / 1678 ms, 17 [*]
``sigma_m`` from the Leap flags     10.0 / 34 / 214 ms, 16  10.5 / 28 / 199 ms, 11
+ elbow, wrist, hand [**]           9.9 / 30 / 69 ms, 8     10.0 / 26 / 91 ms, 7
+ and the TCP's axes [**]           8.1 / 27 / 71 ms, 3     9.5 / 24 / 78 ms, 4
+ elbow, wrist, hand                9.7 / 31 / 69 ms, 8     10.0 / 26 / 89 ms, 7
+ and the TCP's axes (the CLI's)    8.0 / 27 / 59 ms, 3     9.5 / 24 / 78 ms, 3
uniform weights, 1e-4               8.7 / 33 / 519 ms, 24   8.9 / 26 / 1683 ms, 16 [*]
``sigma_m`` from the Leap flags     7.8 / 29 / 223 ms, 11   8.6 / 24 / 187 ms, 9
+ elbow, wrist, hand                7.7 / 24 / 68 ms, 5     8.3 / 23 / 86 ms, 4
+ and the TCP's axes (the CLI's)    6.4 / 20 / 59 ms, 2     7.1 / 20 / 87 ms, 2
==================================  ======================  ===========================

[**] with the hand's Kinect noise (``kinect_sigma_hand_m``) for every joint the Leap
did not see, instead of each joint's own (the two rows below).

[*] and one extra segment.

Other point sets (tried on seeds 0-15 alongside elbow, wrist, hand, which follows the
rule above rather than these numbers): + elbow, wrist 4 and 6 beyond 50 ms (worst 78,
87 ms); + all five (elbow, wrist, hand, hand tip, thumb) 11 and 9 (worst 81, 115 ms);
the TCP with its axes alone 10 and 11 (worst 126, 114 ms). The axes' length does not
matter (0.1 and 1 m: the same boundaries). Counts differ by ±2 with details that should
not matter (e.g. the grid's phase), so small differences are noise. The joint fit costs
~0.43 s CPU per 30 s session against ~0.12 s for the TCP alone.

The boundaries that were left beyond 50 ms at 1e-4 on seeds 0-31 (53-87 ms) were two
ends of reaches that only the Kinect saw (seeds 7 and 9, 59 and 57 ms: TCP, wrist and
hand 1-5 cm off, at seed 7 an occlusion burst's 5 cm bias over the reach's end; the
elbow 3-7 mm but moving only 16 mm in the last 150 ms) and two where the Leap saw the
hand (seed 20): the end of a slow, short reach (87 mm in 1.56 s, 87 ms) whose last 300
ms move the TCP 3 mm while its own error (``kinect`` frame, the body frame's part now
steady at ~1.4 mm) swings by +-2 mm within 0.2 s, and a start 53 ms off. For scale, the
Cramér-Rao bound of the end of that reach under white 1 mm noise at 30 Hz (1-D, the
model with ``t0``, ``t1`` and a path polynomial, no prior): 8.7 ms (1 sd) for a straight
path, 17 ms for a quadratic, 42 ms for this quartic; 2.9 / 5.7 / 14.5 ms for 200 mm in 1
s. The bend prior is what keeps the curved path from costing that precision, and a slow,
short reach is where it cannot fully. Tried at 1e-4 and dropped (beyond 50 ms, seeds
0-15 / 16-31 against 2 / 2; within the noise of +-2 or worse): the smoother's Inferred
factor on the Kinect-only TCP, wrist and hand ``sigma`` 1 / 3; a longer fit window (0.5
and 1 s of rest beyond the search instead of 0.2) 0 / 3 and 0 / 3, but medians 7.4-7.6 /
7.9-8.8 ms; the same bounded by the previous motion's refined end and 0.3 s before the
next one's detected start 2 / 2 and 2 / 2; a bend prior growing with the square of the
path length (a joint-space reach's sagitta) 8 / 15, with its square root 2 / 1. Also
dropped (seeds 0-95 after the gap fix, against 20 beyond 50 ms): a bend prior split
into the component along each point's chord and the two across it (the true synthetic
paths bend 0.37 and 0.87 path lengths RMS, medians over 52 reaches), along / across
0.3 / 0.6: 23 (and one reach missed), 0.15 / 0.3: 37, 0.15 / 0.6: 54 (one missed), 0.2 /
0.45: 31, 0.45 / 0.3: 30, 0.3 / 0.2: 25; the isotropic 0.3 stays.

Features that do not depend on the body frame do not help, because every one of them
needs a Kinect-only joint as its reference. The body frame's error is mostly its
rotation (0.28-0.39 deg RMS, 2.2-3.2 mm at the TCP; its origin's 0.9 mm), from the
Kinect trunk joints' slow 1.2-2 mm errors; the fused shoulder is as bad (2.2 mm, 2.0
after a 1 s moving mean) and the elbow worse (4.6, 2.0), while the Leap-seen wrist,
hand and TCP are 0.9-1.4 mm (0.3-0.5) in the ``kinect`` frame, which the trunk's sway
moves by centimetres. Measured signal to noise near the boundaries (seeds 0-15, 387
Leap-seen boundaries: true motion in the first or last 150 ms over the error's RMS
about its mean in the second before, median): TCP 1.9, hand 1.7, wrist 1.3, elbow
0.26 in the body frame; TCP 3.9 in the ``kinect`` frame (but its pauses sway);
wrist, hand, hand tip in the frame of the upper arm and forearm 0.25-0.32;
shoulder-wrist, shoulder-TCP distances 0.67, 0.98. Beyond 50 ms on seeds 0-15 / 16-31
(the CLI's set: 3 / 3): the TCP with, instead of that set, elbow, wrist and hand
relative to the shoulder in the ``kinect`` frame 14 / 10, in the ``kinect`` frame 8 / 9,
the three shoulder distances 22 / 21, the points in the upper arm and forearm's frame
16 / 15, the elbow and wrist angles 20 / 14; on top of the CLI's set (before the fused
noise: 3 / 4) the distances 4 / 7, hand and hand tip from the elbow 3 / 4, the angles
4 / 5, the arm-frame points 3 / 3 (median 8.0 / 9.2 ms; with the fused noise 3 / 2,
worst 62 / 74 ms; not kept: within the noise of ±2, no better on seeds 0-15, and 0.15 s
more CPU). The TCP, its axes, elbow, wrist and hand in the
``kinect`` frame with a quadratic rigid drift shared by all points (the sway) 52 / 46.
A small rigid motion of the estimated body frame shared by every point, linear in time
over the fit window (Schur complement of the per-point fits): 9 / 13 (rotation and
translation), 4 / 6 (translation), 3 / 4 but median 9.2 / 9.8 ms (rotation); 1 s CPU.
Without the elbow (wrist, hand and axes) 6 / 4; the hand and axes 6 / 5. The TCP's own
noise from the fused HandTip and Thumb instead of ``tcp_sigma_m``: 3 / 3, the same.
At the four Leap-seen boundaries left at 0.001 the TCP's own error (``kinect`` frame)
stays within 1-2 mm, while the body frame's part of it swings by 2-12 mm within 0.5 s
(its rotation error changes at a median 0.3-0.5 deg/s, in the pauses as in the reaches,
seeds 0, 14, 20, 21): what would fix them is a steadier body frame, not the fit. The
trunk process noise 1e-4 gave that (the maximum-likelihood value of the synthetic
trunk) and fixed two of them (seeds 14 and 21).

Tried and dropped (worse on seeds 0-15): whitening the points by their error covariance
in the pauses (combinations with independent errors, still of the model's form: 12
beyond 50 ms with elbow and wrist, 50 with all five points; the pauses' error
correlation is not the motions'); an AR(1) model of the errors' time correlation
(generalised least squares, the lag-1 correlation measured in the pauses: 14-18); a
linear or quadratic drift per point (12-14); the raw Leap TCP, palm and wrist samples
(on their own time stamps, 110 Hz) as further points (8-10, against 6 for the same
fit without them; 6 s CPU per session). Where the error comes from, for the smoother:
2.0-2.7 mm of the processed TCP's 2.2-2.9 mm RMS error (seeds 0, 2, 3, 8, 13) is the
body frame's (slow: 0.3 mm left after removing its 1 s moving mean); with the true
body frame the joint fit of the elbow, wrist and hand gives median 6.2 ms and 5
beyond 50 ms (8 with the estimated one). Without the split four pairs of reaches were
merged (errors of 2 s).

2026-12-13, the joint-space refinement (step 4 of the module). The paths above are free
per point, five coefficients per coordinate; the synthetic arm (like the thesis's model)
moves all seven joints on one minimum-jerk profile, 14 numbers in all. Fitting that model
to least-squares joint angles, each frame weighed by its angles' information matrix
``JᵀWJ``, on seeds 0-95 (the CLI's fit, ``processed`` against ``processed-points``): 6
beyond 50 ms against 20, median 3.1 against 6.4 ms, p90 10.6 against 19.5; where the Leap
saw the hand 1 against 9 (RMS 7.0 against 11.8 ms), where only the Kinect did 5 against
11 (RMS 18.3 against 28.3 ms). On the way there: with the true arm geometry and the true
angles as the inverse kinematics' start, seeds 0-47 gave 3 against 7; starting every frame
at the natural pose and measuring the geometry from the session changed nothing on seeds
0-3 (sweeps that restart each frame from its neighbours' angles changed no frame). Each
joint weighed by its own pause variance instead of the information matrices: 7 beyond
50 ms on seeds 0-3, against 0 (the angles' errors are strongly correlated across joints).
Huber weights per frame on ``√(rᵀ I r)``: 7 and one reach lost, against 6 and none. The
standard errors' correlation time, on seeds 0-47: 0.5 s gave median |z| 0.38 (standard
errors too large), 0.2 s 0.60, 0.15 s 0.69; 0.2 s was chosen, and seeds 48-95 gave 0.69,
|z| > 2 for 4.5 %. The reduced chi-square of the joint-space fit, seeds 0-95: median 1.16,
p90 2.21, p99 3.97, largest 8.32, so the limit of 10 changes none of them. The failures
left: seed 61's first reach (its start, Kinect-only, 81 ms off, 23 before; its end,
Leap-seen, 147 ms, 114 before), seed 48's first reach's start (Kinect-only, 91 ms, as
before), and Kinect-only boundaries of seeds 7, 35 and 42 (60, 57, 54 ms; 31, 62, 60
before). Tried after it and dropped (seeds 0-95, against 6): the information of the
frames that only the Kinect saw divided by 4: 10 beyond 50 ms, by 16: 12 and one reach
lost, multiplied by 2 or 4: 6 and 6; their TCP axes' noise times 3 or 10: 6 and 6; their
elbow's noise halved: 6; their wrist's, hand's and TCP's doubled: 8. Keeping the
joint-space boundaries only where both standard errors are below the points' fit's: 9;
per boundary, the one with the smaller standard error: 8.

Longer sessions (``--duration 600``, seeds 0-3: 1097 reaches, 2194 boundaries): 3 reaches
missed and 1 extra motion with either fit, 17 beyond 50 ms (20 without the joint-space
refinement), median 2.9 ms (6.2). The missed ones are reaches of 7-14 cm that only the
Kinect saw, which the noise test (``segment_min_distance_sigmas``) dropped (seed 0:
328.0-329.4 s and 330.4-332.1 s; seed 2: 592.5-594.3 s, split in two and both parts
dropped); the extra one a reach of seed 3 split in two (365.6 s). Of the 17, 14 are
Kinect-only boundaries (124 in all). A Wald test of the joint-space fit's travel ``b``
against its covariance, to tell such reaches from the Kinect hand's swings, separated
them too thinly to ship: the dropped swings reached 605, the true motions went down to
1280. The elbow's own displacement did separate them: the 15 dropped swings (seeds 0-95
and the 10-minute 0-3) moved it 0.95 times its noise or less, the 3 dropped reaches 2.8,
5.3 and 6.7 times; so a motion the noise test drops is now kept when the elbow moved
twice its noise (``segment_min_elbow_sigmas``). Fresh seeds checked it: 96-191 (30 s)
missed 7 reaches without it, 3 with it; 4-7 (10 minutes) 4 and 1; neither added a motion.
On the 10-minute seeds 0-3 it finds the 3 (none missed, still the 1 extra, 16 beyond
50 ms).

Fresh seeds 96-191 (30 s, 1247 reaches), everything as the CLI: 3 missed, 0 extra, 24
beyond 50 ms (17 of them among the 185 Kinect-only boundaries), median 3.2 ms; without
the joint-space refinement 52 beyond 50 ms, median 6.5 ms. Seeds 0-95 chose the method,
so these are the honest numbers. One of the 3 is seed 102's reach 4, which moves the TCP
1.1 cm in 1.87 s (the arm moves; its peak TCP speed is below the start threshold): the
true TCP misses it too. Four of the 24 are the boundaries of seed 119's reaches 4 and 5,
merged into one motion (10.87-13.97 s) through a pause that only the Kinect saw;
``errors_ms`` matches each true reach to the first segment it overlaps, so a merge counts
as large boundary errors (0.12-2.8 s), not as a missed reach.

The next session (the same date). Where the failures come from: an occluded Kinect hand is
Inferred, noisier and biased for 0.2-0.8 s (the generator's occlusion bursts; real Kinect
v2 Inferred joints are biased too), and the smoothed TCP and arm follow it where the Leap
does not see the hand (seed 104's reach 1: 67 mm TCP error and 44 degrees in q6 over the
burst, its start 142 ms off). Of the 185 Kinect-only boundaries of seeds 96-191, the 44
with an Inferred hand within 0.5 s had 10 beyond 50 ms, the other 141 had 7. The fused
``confidence`` says so (0.5 for an Inferred sample, below 1 for a bridged one), so those
samples now weigh as the smoother weighs them (``tcp_sigma_m``, ``arm_points_in_body``:
the Kinect noise times ``kinect_inferred_factor``, 3): seeds 96-191 22 beyond 50 ms and 2
missed (24 and 3), seeds 0-95 5 (6). A factor of 10 instead: 21 and 5; with the masks
grown by 3 or 6 frames: worse (22). Tried and dropped: the information of the wrist's
angles (q5-q7, or q4-q7, q6-q7) removed from the Kinect-only frames (the marginal
information of the others): 27-29 against 24. An ideal check of the joint-space fit:
the true angles plus white noise drawn from the processed frames' own information
matrices give median 3.2 ms and 3 of 1234 joint-space boundaries beyond 50 ms (seeds
96-143; the CLI's fit of the real angles: the same median, and 22 beyond 50 ms on
96-191): the median is what the frames' information allows, the tail beyond 50 ms comes
from the processed angles' slow errors. The Cramér-Rao bound from the raw samples
(``bench_segmentation_bound.py``) is lower still, a median of 1.2 ms: the processed
angles' information matrices hold less than the sensors measured. Tried and dropped: the
raw Kinect samples (in the estimated body frame) instead of the smoothed ones on the
Kinect-only frames, for the inverse kinematics and the points' fit (seeds 96-143,
against 13 beyond 50 ms): elbow, wrist and hand 15, the elbow alone 17, and the TCP from
the raw hand tip and thumb too 21.

Two reaches of seeds 96-191 were lost to gaps of the TCP. Seed 164's reach 8 starts in a
0.63 s gap (19.30-19.93 s) that also holds the end of the pause before it: its joint-space
fit was 11 ms off, but the start position, looked for within the fit window only, was
NaN, and the distance test dropped the motion. Seed 119's reach 4 ends 0.16 s after a
gap that cut its speed's run off at the reach's peak: the first guess of its end was the
gap's start, and the fitted end (11.09 s, 42 ms off) was cut back to the fit window's
edge, inside the gap, where again no position was found; the next motion then took the
reach's tail. Now the rest position comes from the data up to the neighbouring motion,
and a boundary next to a gap may lie beyond the window, up to the neighbouring run (the
window's data stay as they were: widening the window over the gap put the next reach's
first frames into seed 131's fit, 106 ms off, and the previous reach's last ones into seed
69's, 81 ms). Seeds 96-191: 18 beyond 50 ms and 1 missed (22 and 2); 0-95 unchanged (5).

Runs whose motions are dropped (too short, too small, below the noise) bounded their
neighbours' boundaries: seed 187's 0.17 s noise blip before reach 5 (its run ending at
11.18 s, its fit at 11.07 s) held the reach's fitted start (11.05 s) at 11.18 s, 122 ms
late. Removing such runs and fitting the rest again without them: seeds 96-191 14 beyond
50 ms, 0-95 3, but the 10-minute seeds 0-7 30 and one more reach missed (28 and 1), and
an 8 mm swing between two reaches (the test of it) moved the first reach's end 0.68 s
late, since its frames then joined the reach's fit window. Kept instead: a second pass
of the clipping only, where a dropped neighbour bounds the boundaries by its fitted
extent and the fit windows by its run as before: 96-191 16 (18), 0-95 3 (5), the
10-minute seeds 0-7 27 (28), none more missed.

The speed of the resting processed TCP is noise: median 0.0034 m/s where the Leap saw
the hand (1.7 sigma per second), 0.031 where only the Kinect did (1.2; p99 0.18), 0.13
where the Kinect hand was Inferred (seeds 0-95, pauses 0.15 s clear of the true reaches).
Above the start and stop thresholds (0.025, 0.015), a Kinect-only pause carried runs on
into the next reach (seed 119) or to the session's end (seed 187). Tried, against 16 /
3 / 27 (96-191 / 0-95 / 10-minute 0-7, the last with 1 missed and 2 extra):
- the stop and start thresholds raised to k sigma per second: k = 2, 14 with 1 extra /
  8 / 31; start at 1.5 k, 12 with 1 extra / 5 / 27;
- each run cut to the part around its highest speed peak above k sigma per second: k =
  2, 12 and one more missed / 3 / 23 with 3 missed; k = 3, 14 and two more missed / 4;
- the same only where the peak is at least 3 times the floor: 8 / 3 / 21 with 3 missed
  (a merged run's second reach, beyond the cut, was lost);
- with the peak that stands highest above the floor instead of the highest one: 9 / 3 /
  21 with 2 missed and 1 extra (kept: ``segment_noise_floor_sigmas = 2``,
  ``_NOISE_PEAK_RATIO = 3``);
- the parts beyond the cut kept as motions of their own where their peaks stand 3 times
  above the floor: 12 with 1 extra / 9 with 3 extra / 34 with 7 extra.

A turn on the spot is a reach that the TCP speed misses: seed 102's reach 4 turns the
forearm 45 degrees and moves the TCP 1.1 cm (the true TCP misses it too), the 10-minute seed
7's reach 78 61 degrees and 6 mm (its end was found 519 ms early). Where the Leap saw the
hand, the detection now also sees the speed that the TCP's turn gives a point
``segment_turn_lever_m`` from it (the larger of the two), and the distance tests the larger
of the TCP's and its axes' displacements (the Kinect's hand orientation is too noisy: its
turn speed in pauses has a median of 0.078 m/s at 10 cm, against 0.005 where the Leap saw
the hand, seeds 96-119). At 10 cm, the Leap-seen pauses' turn noise (99th percentile 0.031
m/s, above the start threshold) split off the ends of reaches as runs of their own: seeds
0-95, 5 beyond 50 ms against 3. At 5 cm (kept; its noise about the TCP's): 0-95 3 (3);
96-191 7 and none missed (9 and 1); the 10-minute seeds 0-7 20 (21), with seed 7's reach
within 50 ms but seeds 5 and 6's still missed (a merged run's second reach, and a 9.6 cm
reach that only the Kinect saw).

A fitted motion must overlap the run it was detected from. The 10-minute seed 3 had a
Kinect-only blip of speed after reach 218 (500.44-501.21 s), whose fit (standard errors
0.41 s) found the next reach instead (501.26-502.22 s): it was kept, as an extra motion,
and held reach 219's start 0.54 s late. Such a fit is now dropped: the 10-minute seeds
0-7 18 beyond 50 ms and no extra motion (20 and 1); the 30 s seeds unchanged.

Tried and dropped on 2026-12-13 (against 3 / 7 / 18): the joint fit's residuals
whitened as an Ornstein-Uhlenbeck process (each frame's angles by its information, then
``(u_k - rho u_(k-1)) / sqrt(1 - rho^2)`` with ``rho = exp(-dt / tau)``) to model the
processed angles' slow errors: tau 0.03 s, 4 on 0-95; 0.07 s, 6; 0.2 s, 32, median 4.7
ms (3.1): the slow errors are not of that form, and differencing throws away the levels
that pin a boundary. A dropped neighbour whose own fit is unresolved (standard error
above ``segment_joint_max_sigma_s``) bounding no boundary: 0-95 and 96-191 unchanged,
the 10-minute seeds 0-7 19 (it fixed one, seed 4's reach 129, 146 -> 77 ms, and put seed
0's reaches 152-153, whose own standard errors are 0.18-0.28 s, beyond 50 ms).

Fresh seeds, first run with the method above (the CLI's fit; the previous stop's method,
ec30703, in brackets): seeds 192-287 (30 s, 1260 reaches), none missed or extra, 10
boundaries beyond 50 ms (9; the one more is seed 212's reach 4 end, 48.0 -> 50.3 ms), 7
of the 130 Kinect-only ones and 3 of the 2390 the Leap saw, median 3.1 ms, p90 10.0 ms.
The 10-minute seeds 8-15 (2177 reaches): none missed, 1 extra, 11 beyond 50 ms (2 extra,
13), 9 of the 248 Kinect-only boundaries, 2 of the 4106 the Leap saw, median 3.1 ms.

What the fresh seeds showed, and was not fixed: seed 237's reach 10 (Leap-seen) has a
Leap dropout of 0.23 s inside it (7 frames, 6 of them with an Inferred Kinect hand, 75
mm), which raises the speed's noise floor there to 0.15 m/s, above the reach's 0.11
(the smoothed TCP is not that noisy: the Leap frames on both sides hold it, but the
floor takes each frame's Kinect sample's noise): the cut at the floor ends
the motion in the dropout, and its end is found 0.73 s early. Tried on it, and dropped
(against 3 / 7 / 10 / 18 on 0-95 / 96-191 / 192-287 / the 10-minute 0-7): the floor
from the noise the smoothed speed sees (the frames' sigma weighted by the squared
derivative filter: the dropout's floor about a third), 3 / 8 / 10, seed 237's start then
0.46 s late (the cut kept the reach's other side); a stretch at the floor counting as
rest only if it lasts 0.15 s, 4 / 7 / 10 / 18, or 0.3 s, 4 / 11 / 9 / 18; the frames'
sigma opened (a grey opening, minimum then maximum filter) over 0.15 s so that a raised
floor narrower than a pause is no floor, with the same-motion rule below: 4 / 7 / 9 / 19 /
11 against 3 / 7 / 9 / 18 / 11 (seed 237 not fixed: its raised floor is wider). The 10-minute
seed 15's reach 234 started 133 ms late (standard error 9 ms): the dropped Kinect-only
blip before it, its fit unresolved (0.33 s), bounded it by its fitted end (see above for
not bounding by such fits).

Then, looking at seed 242 of the fresh set (so 192-287 and the 10-minute 8-15 are no
longer fresh): its reach 11, Kinect-only but for its end, was split; the Leap-seen tail's
run (24.65-24.82 s) was dropped, but its start still bounded the reach's end (fitted
24.92 s, found 0.30 s early), though the dropped run's own fit had found the same reach
(23.58-24.94 s). A dropped run whose fit overlaps this motion's by more than half of the
longer now bounds nothing: 242's end 32 ms off; 0-95 3, 96-191 7, 192-287 9 (10), the
10-minute 0-7 18 and 8-15 11 (both unchanged). Tried first: not bounding by a dropped
run that lies inside this motion's fit where its standard error is at most 0.1 s: 3 / 7 /
8 / 18 / 10, but the 8 mm swing test's first reach, whose fit the swing dragged 0.97 s
beyond its data, then ended 1.17 s late (a unit test: 300 ms); without the standard
error's condition also seed 0's reaches 152-153 of the 10-minute set (19).

Seed 237's dropout, fixed at the smoother's depth (2026-12-13, ``segment_motions``'
``smoother``): a frame's sigma for the noise floor is its own times the ratio of the
smoothed velocity's posterior standard deviation (the smoother's model and process noise,
one coordinate, from the frames' sigma) to that of a chain of frames all as noisy as it.
The dropout's 75 mm frames get 0.30-0.40 of it; a long stretch of one noise keeps its
own. The model is conservative: on the 10-minute seeds 0-15, the processed TCP's velocity
error in Kinect frames whose ratio is 0.3-0.5 has 0.22 of the RMS of those whose ratio is
about 1 (0.5-0.7: 0.36). Seed 237's reach 10 now ends 14 ms early (its session's worst
boundary: 14 ms); beyond 50 ms: 0-95 3, 96-191 7, 192-287 9 (the dropout's fixed, seed
264's reach 11 end now 68 ms), the 10-minute 0-7 20 (18) and 8-15 9 (11): other Kinect
frames near Leap ones get a lower floor too, and the Kinect-only boundaries around 50 ms
move both ways. 192-287: |z| > 3 for 0.48 % (0.52), worst 176 ms (729). Tried with it and
dropped: the joint fit kept only up to a reduced chi-square of 5 (seed 3's reach 78 of
the 10-minute set: joint fit 66 ms late at 5.8, the points' 17 ms): 4 / 8 / 8 on the 30 s
sets; 3: 6 / 11 / 10. Also dropped: the joint fit's standard-error limit
(``segment_joint_max_sigma_s``) at 0.2 s, 3 / 8 / 10, or 0.05 s, 3 / 9 / 9.

Standard errors of clipped boundaries (2026-12-13): a boundary that a neighbour moved off
its fit kept the fit's standard error (the 10-minute seed 15's reach 234 start, 133 ms
late, 9 ms). The move is now added in quadrature: 8 of the 7510 boundaries of seeds
0-287 change (seed 241's reach 5 end, 73 ms early, 29 -> 100 ms; 266's reach 7, 164 ms,
86 -> 129); none moves. Seeds 0-191: |z| > 3 for 0.66 % (0.68), the Kinect-only ones
0.63 % (0.94), > 2 7.5 % (7.9); the 10-minute seeds 0-15, the failures' standard errors:
seed 15's 132 ms, seed 11's reach 242 end (143 ms early) 21 -> 130 ms, seed 12's reach 35
start (261 ms late) 52 -> 459 ms.

Fresh seeds 288-383 (2026-12-13, at 825b40c): none missed or extra, 6 beyond 50 ms (5 of
the 122 Kinect-only boundaries, 1 of the 2396 the Leap saw), worst 233 ms; and the true
TCP's first boundary beyond 50 ms: seed 290's reach 3 end, 378 ms late. Two changes came
of them. (1) A motion's fit window ends at the neighbouring runs' first guesses, not at
their detected starts and ends (seed 290: the next reach's first 0.15 s, 0.4 mm, were in
the window): the true TCP's 1 ms; the processed rows 3 / 7 / 9 / 7 on 0-95 / 96-191 /
192-287 / 288-383 (seed 304's reach 7 start 47 -> 55 ms), the 10-minute 0-7 19 (20) and
8-15 10 (9). (2) A dropped run does not bound a boundary with a smaller standard error
than its fit's facing one (seed 362: an Inferred hand's 6 cm swing in a pause, fitted to
end at +-36 ms, held the next reach's start, fitted at +-15 ms, 233 ms late): 3 / 7 / 8 /
5, the 10-minute sets 19 and 10, and both unit tests of the rule it refines still hold
(seed 187's blip, the 8 mm swing). Seeds 0-383 then: 20 of 570 Kinect-only boundaries
beyond 50 ms, 3 of 9458 Leap-seen; of the 23, 10 carry a standard error above 50 ms (what
``validate`` warns of), and 11 of the 10005 within 50 ms do; with the joint fit's standard
errors then scaled by the root of its reduced chi-square where above 1, 14 and 27 (|z| > 3
0.61 -> 0.12 %, median |z| 0.63 -> 0.55; counts beyond 50 ms unchanged). The Cramer-Rao
bound (``bench_segmentation_bound.py``) of the Leap-seen failures is far below them: seed
61's reach 0 end 8.3 ms (138 measured), 294's reach 7 end 5.7 (65), 212's reach 4 end 2.8
(50); with the true angles plus only the slow part of the processed ones' error (Gaussian,
0.1 s), seed 294's end is still 62 ms late, and no single input of the inverse kinematics
(shoulder, elbow, wrist, hand, TCP position or orientation) taken from the truth brings it
below 37 ms: the smoothed inputs' correlated errors, spread over all of them. The
Kinect-only failures' bounds are mostly large (seed 350's reach 9 60 ms, 272's reach 3 80,
130's reach 0 60); on seeds 288-383 the bound expects 0.8 Kinect-only boundaries beyond 50
ms, against 4 measured (seed 304's reach 7 start: bound 3.6 ms, 55 measured; 350's reach 8
end: 8.7, 57). Tried and dropped: the fits on the raw Kinect arm joints where only the
Kinect saw the hand (white noise in this world, where the smoothed ones' errors are slow)
instead of the smoothed ones, seeds 288-383: the joint fit's angles from them 9 beyond 50
ms (Kinect-only median 11.8 ms against 6.1), every input from them 21 and 5 extra. Also
dropped: the joint fit kept only where it agrees with the points fit (a Hausman test: each
boundary's difference within 3, or 2, times the square root of the difference of their
variances, at least 5 ms): 14 / 21 / 17 / 19 (k = 3), 14 / 29 / 21 / 21 (k = 2) beyond 50
ms on 0-95 / 96-191 / 192-287 / 288-383, against 3 / 7 / 8 / 5 (the points fit is the
biased one); the elbow's rescue at 1.5 times its noise instead of 2 (the 10-minute seed
6's missed 9.6 cm Kinect-only reach moved the elbow 1.71 times it): 1 extra motion on
192-287. Dropped on 2026-12-13 (against 5 on 288-383 and 3 on 0-95): the inverse-variance
average of the joint fit's and the points fit's boundaries, 7 and 6; the points fit on the
raw Kinect samples of the Kinect-only frames (detection and joint fit as before), its
Kinect-only RMS error 40 ms against 32 (joint fit off in both); the wrist's angles'
information removed on the Kinect-only frames, 5 and 6.

Kept on 2026-12-13: the chained joint-space refinement (``segment_chain_min_sigma_s``; the
module docstring's step 4b): a joint-space boundary with a standard error above 10 ms is
refitted with its joint-space neighbours' reaches in the model, the pause one posture.
Beyond 50 ms, 0-95 / 96-191 / 192-287 / 288-383: 2 / 4 / 6 / 4 against 3 / 7 / 8 / 5,
medians 3.1-3.2 ms as before; 10-minute seeds 0-7 / 8-15: 16 / 5 against 19 / 10. Seeds
0-383: 13 of the 570 Kinect-only boundaries beyond 50 ms (20 before), 3 of the 9458 the
Leap saw (3). Variants: every joint-space boundary refitted (limit 0), 1 / 4 / 6 / 4 with
medians 3.2-3.3 ms. In a prototype outside the module (every neighbour in the model, no
check of the refit): every joint-space boundary, one pass 18, two passes 15; the
Kinect-only boundaries only, 16; a limit of 10 ms, 16, of 20 ms, 17. In the module,
neighbours fitted to the points in the model too: 16, but seed 130's reach 1 start from 32
to 58 ms off (its neighbour 116 and 218 ms off); the refit's own standard errors:
Kinect-only |z| > 3 for 2.3 % on 0-95 (0 % with the larger of the two kept); the motions
fitted to the points refitted too (as joint-space ones where the refit passed): 2 / 4 / 6 /
3, but seed 350's reach 9 from 142 to 206 ms off and seed 242's reach 11 start newly 52 ms
off: dropped.

Tried and dropped on 2026-12-14, seeds 0-383 against 16 beyond 50 ms (median 3.11 ms; the
same session's processing and segmentation as the CLI's): the shoulder angles' (q1-q3, the
ones the body frame's error moves) information scaled in the joint fit by 0.25 / 0.5 / 1.5
/ 2 (each factor on both sides of the matrix): 253 / 54 / 17 / 27 beyond 50 ms, medians 7.3
/ 5.0 / 3.6 / 4.3 ms; the arm joints' process noise (``process_noise``, 50 m^2/s^5) at 15 /
200 / 800 for both the processing and the segmentation's noise floor: 16 (median 3.08 ms;
3 of them other boundaries than at 50), 25 with 6 reaches missed and 1 extra, 25 with 6
missed.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Iterable, Sequence
from typing import TypedDict

import numpy as np
import numpy.typing as npt
from armcap.capture import KinectJoint, generate_session
from armcap.configs import DatasetConfig, ProcessingConfig, SyntheticConfig
from armcap.processing import (
    ARM_POINT_JOINTS,
    ArmJointAngles,
    MotionSegment,
    arm_joint_angles,
    arm_points_in_body,
    boundary_leap_fractions,
    leap_turn_quat_wxyz,
    process_session,
    segment_motions,
    shoulder_in_body,
    tcp_axis_points_m,
    tcp_leap_seen,
    tcp_sigma_m,
)

FloatArray = npt.NDArray[np.float64]


class _Extra(TypedDict, total=False):
    extra_positions_m: FloatArray
    extra_sigma_m: FloatArray
    arm_joints: ArmJointAngles
    elbow_index: int
    turn_quat_wxyz: FloatArray
    smoother: ProcessingConfig


def processed(
    seed: int, duration_s: float = 30.0
) -> tuple[
    npt.NDArray[np.int64],
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    tuple[FloatArray, FloatArray],
    FloatArray,
    FloatArray,
    ArmJointAngles,
    npt.NDArray[np.bool_],
    FloatArray,
]:
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    first = int(session.leap.device_time_ns[0])
    t0_s = float(truth.true_s_from_leap_device_ns(np.array([first]))[0])
    offset_ns = int(round(t0_s * 1e9)) + truth.kinect_clock_offset_ns - first
    result = process_session(
        session.kinect, session.leap, leap2kinect=truth.leap2kinect, clock_offset_ns=offset_ns
    )
    times = result.time_ns
    truth_ns = np.interp(truth.segments_s, truth.kinect_t_s, times.astype(float))
    true_tcp = truth.motion.evaluate(truth.kinect_t_s)["tcp2body"][:, :3, 3]
    sigma_m = tcp_sigma_m(
        result.joint_flags, arm=result.arm, config=ProcessingConfig(), confidence=result.confidence
    )
    extra = arm_points_in_body(
        result.positions_m,
        result.body2kinect,
        result.joint_flags,
        arm=result.arm,
        config=ProcessingConfig(),
        confidence=result.confidence,
    )
    axes = tcp_axis_points_m(result.tcp_quat_wxyz)
    true_state = truth.motion.evaluate(truth.kinect_t_s)
    world2body = np.linalg.inv(true_state["body2world"])
    side = result.arm.capitalize()
    idx = [int(KinectJoint[name.format(side=side)]) for name in ARM_POINT_JOINTS]
    true_points = (
        np.einsum("nij,nkj->nki", world2body[:, :3, :3], true_state["joints_m"][:, idx])
        + world2body[:, None, :3, 3]
    )
    true_axes = tcp_axis_points_m(true_state["tcp_quat_wxyz"])
    true_arm = np.concatenate([true_points, true_axes], axis=1)
    angles = arm_joint_angles(
        shoulder_in_body(result.positions_m, result.body2kinect, arm=result.arm),
        extra[0],
        extra[1],
        result.tcp2body[:, :3, 3],
        result.tcp_quat_wxyz,
        sigma_m,
        arm=result.arm,
    )
    tcp = result.tcp2body[:, :3, 3]
    leap = tcp_leap_seen(result.joint_flags, arm=result.arm)
    turn = leap_turn_quat_wxyz(result.tcp_quat_wxyz, leap)  # as the CLI passes it
    return times, tcp, truth_ns, true_tcp, sigma_m, extra, axes, true_arm, angles, leap, turn


def errors_ms(
    found: Sequence[MotionSegment], truth_ns: FloatArray
) -> tuple[FloatArray, int, FloatArray]:
    """Per true reach (start, end) error of the first overlapping segment and its standard
    errors (ms; NaN if missed), and the count of segments that overlap no reach."""
    spans = [(s.start_ns, s.end_ns) for s in found]
    out: list[tuple[float, float]] = []
    sigma: list[tuple[float, float]] = []
    used: set[int] = set()
    for a, b in truth_ns:
        hits = [i for i, (x, y) in enumerate(spans) if x < b and y > a]
        if not hits:
            out.append((np.nan, np.nan))
            sigma.append((np.nan, np.nan))
            continue
        used.add(hits[0])
        out.append(((spans[hits[0]][0] - a) / 1e6, (spans[hits[0]][1] - b) / 1e6))
        seg = found[hits[0]]
        sigma.append((1e3 * seg.start_sigma_s, 1e3 * seg.end_sigma_s))
    return np.array(out), len(spans) - len(used), np.array(sigma)


NAMES = (
    "processed",
    "processed-points",
    "processed-arm",
    "processed-tcp",
    "processed-uniform",
    "processed-change",
    "true",
    "true+1mm",
    "true+1mm-change",
    "true-arm+white",
)

#: RMS (3-D) of the white noise added to the true TCP for the ``true+1mm`` row.
WHITE_NOISE_M = 1e-3


def run_seed(
    seed: int, duration_s: float = 30.0
) -> tuple[list[str], dict[str, tuple[FloatArray, int, int]], FloatArray]:
    """Per TCP of one seed: its lines of output and (|boundary errors| ms, missed, extra);
    and, per boundary of the ``processed`` row, its error over its standard error, the
    standard error (ms) and the fraction of frames around it that the Leap saw."""
    config = DatasetConfig()
    change = dataclasses.replace(config, segment_path_prior="bend_change")
    (
        times,
        tcp,
        truth_ns,
        true_tcp,
        sigma_m,
        (points, points_sigma),
        axes,
        true_arm,
        angles,
        leap,
        turn,
    ) = processed(seed, duration_s)
    true_segments = [
        MotionSegment(i, int(a), int(b), 0.0, 0.0) for i, (a, b) in enumerate(truth_ns)
    ]
    leap_fraction = boundary_leap_fractions(times, leap, true_segments).ravel()
    rmse_mm = 1e3 * np.sqrt(np.nanmean(np.sum((tcp - true_tcp) ** 2, axis=1)))  # valid frames
    floor: _Extra = {"smoother": ProcessingConfig()}  # the CLI's, wherever it has sigma_m
    arm: _Extra = {
        **floor,
        "extra_positions_m": points,
        "extra_sigma_m": points_sigma,
        "elbow_index": 0,
    }
    joint: _Extra = {
        **floor,
        "extra_positions_m": np.concatenate([points, axes], axis=1),
        "extra_sigma_m": np.concatenate([points_sigma, np.repeat(sigma_m[:, None], 3, 1)], 1),
        "elbow_index": 0,
        "turn_quat_wxyz": turn,
    }
    cli: _Extra = {**joint, "arm_joints": angles}
    rng = np.random.default_rng(seed)
    noisy_tcp = true_tcp + rng.normal(0.0, WHITE_NOISE_M / np.sqrt(3.0), true_tcp.shape)
    # the true TCP and arm points with white noise of the processed ones' RMS error (3-D)
    arm_m = np.concatenate([points, axes], axis=1)
    arm_rms_m = np.sqrt(np.nanmean(np.sum((arm_m - true_arm) ** 2, axis=-1), axis=0))
    white_tcp = true_tcp + rng.normal(0.0, rmse_mm * 1e-3 / np.sqrt(3.0), true_tcp.shape)
    white_arm = (
        true_arm + rng.normal(0.0, 1.0, true_arm.shape) * (arm_rms_m / np.sqrt(3.0))[None, :, None]
    )
    runs: tuple[tuple[str, FloatArray, FloatArray | None, _Extra, DatasetConfig], ...] = (
        ("processed", tcp, sigma_m, cli, config),
        ("processed-points", tcp, sigma_m, joint, config),
        ("processed-arm", tcp, sigma_m, arm, config),
        ("processed-tcp", tcp, sigma_m, floor, config),
        ("processed-uniform", tcp, None, {}, config),
        ("processed-change", tcp, sigma_m, joint, change),
        ("true", true_tcp, None, {}, config),
        ("true+1mm", noisy_tcp, None, {}, config),
        ("true+1mm-change", noisy_tcp, None, {}, change),
        ("true-arm+white", white_tcp, None, {"extra_positions_m": white_arm}, config),
    )
    rmse_of = {
        name: 1e3 * WHITE_NOISE_M if name.startswith("true+1mm") else rmse_mm for name in NAMES
    }
    rmse_of["true"] = 0.0
    lines: list[str] = []
    z: FloatArray = np.zeros(0)
    out: dict[str, tuple[FloatArray, int, int]] = {}
    for name, positions, sigma, kwargs, run_config in runs:
        t0 = time.process_time()
        found = segment_motions(times, positions, config=run_config, sigma_m=sigma, **kwargs)
        elapsed = time.process_time() - t0
        err, extra, sigma_ms = errors_ms(found, truth_ns)
        missed = int(np.isnan(err[:, 0]).sum())
        out[name] = (np.abs(err).ravel(), missed, extra)
        if name == "processed":
            z = np.stack([(err / sigma_ms).ravel(), sigma_ms.ravel(), leap_fraction])
        worst = np.abs(err).max(axis=1)  # NaN: missed
        per_reach = ", ".join(f"{w:.0f}" if np.isfinite(w) else "missed" for w in worst)
        lines.append(
            f"seed {seed} {name:17s} TCP RMSE {rmse_of[name]:.1f} mm: "
            f"{len(truth_ns)} reaches, missed {missed}, extra {extra}, "
            f"{elapsed * 1e3:.0f} ms CPU; worst boundary per reach (ms) [{per_reach}]"
        )
    return lines, out, z


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("seeds", nargs="*", type=int, metavar="SEED", help="default 0-15")
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    parser.add_argument(
        "--duration", type=float, default=30.0, help="session length, s (default 30)"
    )
    args = parser.parse_args()
    jobs = args.jobs
    seeds = args.seeds or list(range(16))
    pooled: dict[str, list[np.ndarray]] = {name: [] for name in NAMES}
    counts = {name: [0, 0] for name in NAMES}  # missed, extra
    results: Iterable[tuple[list[str], dict[str, tuple[FloatArray, int, int]], FloatArray]]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(run_seed, seeds, [args.duration] * len(seeds)))
    else:
        results = (run_seed(seed, args.duration) for seed in seeds)
    zs: list[FloatArray] = []
    for lines, out, z in results:
        zs.append(z)
        print("\n".join(lines), flush=True)
        for name, (err, missed, extra) in out.items():
            pooled[name].append(err)
            counts[name][0] += missed
            counts[name][1] += extra
    print(
        f"seeds {seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds
    )
    for name, parts in pooled.items():
        a = np.concatenate(parts)
        missed, extra = counts[name]
        over = int(np.sum(~(a < 50.0)))  # NaN (missed) counts as over
        met = missed == 0 and extra == 0 and over == 0
        print(
            f"{name:17s} TCP: {a.size} boundaries, missed {missed}, extra {extra}, "
            f"median {np.nanmedian(a):.1f} ms, p90 {np.nanpercentile(a, 90):.1f}, "
            f"worst {np.nanmax(a):.1f}, over 50 ms {over}: target {'MET' if met else 'NOT MET'}"
        )
    z, sigma_ms, leap_fraction = np.concatenate(zs, axis=1)
    errors = np.concatenate(pooled["processed"])
    for label, part in (
        ("", np.ones(z.size, bool)),
        (" (Leap saw the hand)", leap_fraction >= 0.5),
        (" (Kinect only)", ~(leap_fraction >= 0.5)),
    ):
        abs_z = np.abs(z[part])
        abs_z = abs_z[np.isfinite(abs_z)]
        err = errors[part]
        print(
            f"processed{label}: {part.sum()} boundaries, {int(np.sum(~(err < 50.0)))} beyond "
            f"50 ms, RMS {np.sqrt(np.nanmean(err**2)):.1f} ms; standard errors median "
            f"{np.nanmedian(sigma_ms[part]):.1f} ms, |error / standard error| median "
            f"{np.median(abs_z):.2f} (normal 0.67), > 2 {100 * np.mean(abs_z > 2):.1f} % (4.6), "
            f"> 3 {100 * np.mean(abs_z > 3):.2f} % (0.27)"
        )


if __name__ == "__main__":
    main()
