within SoftGrasp.Functions;
function contactStiffness "Contact stiffness K = 2*Psi*sqrt(R) of a hemispherical tip (eq. 6); with n = 1.5 this is Hertz's law up to the factor 2/3"
  input Real Psi(unit = "Pa") "Effective modulus (eq. 7)";
  input Real R(unit = "m") "Fingertip radius";
  output Real K "Contact stiffness, N/m^n";
algorithm
  K := 2*Psi*sqrt(R);
end contactStiffness;
