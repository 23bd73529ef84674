within SoftGrasp.Functions;
function edgeSpringForce "Tension of a nonlinear edge spring: f = k*L0*(eps + beta*eps^3), eps = (L - L0)/L0"
  input Real L(unit = "m") "Current length";
  input Real L0(unit = "m") "Rest length";
  input Real k(unit = "N/m") "Small-strain stiffness (springStiffness)";
  input Real beta(unit = "1") "Cubic hardening: beta = 0 is linear; foams stiffen as they densify, beta > 0";
  output Real f(unit = "N") "Tension (positive pulls the end nodes together)";
protected
  Real eps(unit = "1");
algorithm
  eps := (L - L0)/L0;
  f := k*L0*(eps + beta*eps^3);
end edgeSpringForce;
