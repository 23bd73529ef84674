within SoftGrasp.Functions;
function effectiveModulus "Effective contact modulus Psi = 1/((1-nu1^2)/E1 + (1-nu2^2)/E2) (eq. 7)"
  input Real E1(unit = "Pa") "Young's modulus of the fingertip";
  input Real nu1(unit = "1") "Poisson's ratio of the fingertip";
  input Real E2(unit = "Pa") "Young's modulus of the object";
  input Real nu2(unit = "1") "Poisson's ratio of the object";
  output Real Psi(unit = "Pa") "Effective modulus";
algorithm
  Psi := 1/((1 - nu1^2)/E1 + (1 - nu2^2)/E2);
end effectiveModulus;
