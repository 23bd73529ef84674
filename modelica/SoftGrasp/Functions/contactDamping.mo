within SoftGrasp.Functions;
function contactDamping "Contact damping C = 4*pi*R*gamma (eq. 8)"
  input Real R(unit = "m") "Fingertip radius";
  input Real gamma(unit = "N.s/m2") "Damping constant of the material pair";
  output Real C(unit = "N.s/m") "Contact damping coefficient";
algorithm
  C := 4*3.14159265358979323846*R*gamma;
end contactDamping;
