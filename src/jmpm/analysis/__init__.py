"""Around a run: closed-form and semi-analytic references (`analytic`), calibration by gradient
descent (`inverse`) and forecasts from it (`forecast`), comparisons with the FEM reference (`compare`),
plots (`plotting`) and triaxial tests of one element (`triaxial`)."""
