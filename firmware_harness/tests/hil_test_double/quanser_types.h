/* TEST DOUBLE of the Quanser HIL SDK header of the same name: only the types that
 * daq_quanser.c uses. Linked into test executables only, never into lfjc_fw. */
#ifndef LFJC_HIL_TEST_DOUBLE_QUANSER_TYPES_H
#define LFJC_HIL_TEST_DOUBLE_QUANSER_TYPES_H
typedef int t_int;
typedef unsigned int t_uint;
typedef int t_int32;
typedef unsigned int t_uint32;
typedef double t_double;
typedef char t_boolean;
typedef t_int t_error;
#endif
