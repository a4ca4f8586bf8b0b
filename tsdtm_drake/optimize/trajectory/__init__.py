"""The minimum-time deployment pipeline: the reduced (path) model, DirectCollocation on it, the TOPP-RA and
full-coordinate checks, the replay in the full SAP Diagram, and the study that runs them (`study.optimize_deployment`).

Modules: config (trajopt.json as a frozen value), reduced, collocation, toppra_check, full_coordinate, replay, study.
It may use the shared solver layer (tsdtm_drake.optimize.snopt), never the design pipeline."""
