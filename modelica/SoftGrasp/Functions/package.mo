within SoftGrasp;
package Functions "Contact law (eqs. 4-10 of the paper) and nonlinear edge spring law"
end Functions;
