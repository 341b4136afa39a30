/* TEST DOUBLE of the Quanser SDK message API (error text). */
#ifndef LFJC_HIL_TEST_DOUBLE_QUANSER_MESSAGES_H
#define LFJC_HIL_TEST_DOUBLE_QUANSER_MESSAGES_H
#include <stddef.h>
#include "quanser_types.h"
t_error msg_get_error_messageA(const char *locale, t_error error_code, char *buffer, size_t length);
#define msg_get_error_message msg_get_error_messageA
#endif
