"""The design-optimisation pipeline of the ring (docs/design.md), a stage of its own: it may use the shared optimize/
modules (snopt.py), never optimize.trajectory.

- config: design.json as a frozen value (DesignConfig);
- sizing: K and M affine in the per-group section constants, exact eigenvalue sensitivities;
- model: the design model of one ring (RingDesign: design vector, responses, buckling, constraints);
- sqp: the SQP (`solve` of a `Problem` -> `Solution`, with status optimal / feasible / infeasible);
- refine: verification and refinement on the converged model (`solve_refined`, `correct_to_verified`, `Route`);
- sweeps: the best over units and materials, the Pareto front;
- paper: the paper's designs through our model;
- tube: a single tube with a known optimum;
- surrogate: the paper's neural-surrogate route (Dask workers import its `evaluate_sample`);
- materials: the materials selection; kinematic_fit: the paper's GA-SQP-NN curve fit.
"""
