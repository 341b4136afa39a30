/* TEST DOUBLE of the Quanser HIL SDK's hil.h: the subset a position loop needs, with
 * the published signatures. Implemented over the virtual cart in
 * hil_test_double.c; linked into test executables only. */
#ifndef LFJC_HIL_TEST_DOUBLE_HIL_H
#define LFJC_HIL_TEST_DOUBLE_HIL_H
#include "quanser_types.h"
#include "quanser_errors.h"
#include <stddef.h>

typedef struct tag_card *t_card;
typedef struct tag_task *t_task;

/* As in the SDK's hil.h: SYSTEM_CLOCK_n < 0, HARDWARE_CLOCK_n = n (only what is used). */
typedef enum tag_clock {
    SYSTEM_CLOCK_1 = -1,
    HARDWARE_CLOCK_0 = 0,
    HARDWARE_CLOCK_1 = 1
} t_clock;

/* As in the SDK's hil.h (hil_task_set_buffer_overflow_mode). */
typedef enum tag_buffer_overflow_mode {
    BUFFER_MODE_ERROR_ON_OVERFLOW,
    BUFFER_MODE_OVERWRITE_ON_OVERFLOW,
    BUFFER_MODE_DISCARD_ON_OVERFLOW,
    BUFFER_MODE_WAIT_ON_OVERFLOW,
    BUFFER_MODE_SYNCHRONIZE,
    NUMBER_OF_BUFFER_OVERFLOW_MODES
} t_buffer_overflow_mode;

typedef enum tag_encoder_quadrature_mode {
    ENCODER_QUADRATURE_NONE = 0,
    ENCODER_QUADRATURE_1X = 1,
    ENCODER_QUADRATURE_2X = 2,
    ENCODER_QUADRATURE_4X = 4
} t_encoder_quadrature_mode;

t_error hil_open(const char *card_type, const char *card_identifier, t_card *card);
t_error hil_close(t_card card);
t_error hil_set_encoder_counts(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                               const t_int32 buffer[]);
t_error hil_set_encoder_quadrature_mode(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                        const t_encoder_quadrature_mode buffer[]);
t_error hil_set_analog_output_ranges(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                     const t_double minimums[], const t_double maximums[]);
t_error hil_read_encoder(t_card card, const t_uint32 channels[], t_uint32 num_channels, t_int32 buffer[]);
t_error hil_write_analog(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                         const t_double buffer[]);
t_error hil_watchdog_set_analog_expiration_state(t_card card, const t_uint32 channels[],
                                                 t_uint32 num_channels, const t_double voltages[]);
t_error hil_watchdog_start(t_card card, t_double timeout);
t_error hil_watchdog_reload(t_card card);
t_error hil_watchdog_stop(t_card card);
t_error hil_watchdog_clear(t_card card);
t_error hil_set_card_specific_options(t_card card, const char *options, size_t options_size);
t_error hil_read(t_card card, const t_uint32 analog_channels[], t_uint32 num_analog_channels,
                 const t_uint32 encoder_channels[], t_uint32 num_encoder_channels,
                 const t_uint32 digital_lines[], t_uint32 num_digital_lines,
                 const t_uint32 other_channels[], t_uint32 num_other_channels,
                 t_double analog_buffer[], t_int32 encoder_buffer[], t_boolean digital_buffer[],
                 t_double other_buffer[]);
t_error hil_read_write(t_card card,
                       const t_uint32 analog_input_channels[], t_uint32 num_analog_input_channels,
                       const t_uint32 encoder_input_channels[], t_uint32 num_encoder_input_channels,
                       const t_uint32 digital_input_lines[], t_uint32 num_digital_input_lines,
                       const t_uint32 other_input_channels[], t_uint32 num_other_input_channels,
                       const t_uint32 analog_output_channels[], t_uint32 num_analog_output_channels,
                       const t_uint32 pwm_output_channels[], t_uint32 num_pwm_output_channels,
                       const t_uint32 digital_output_lines[], t_uint32 num_digital_output_lines,
                       const t_uint32 other_output_channels[], t_uint32 num_other_output_channels,
                       t_double analog_input_buffer[], t_int32 encoder_input_buffer[],
                       t_boolean digital_input_buffer[], t_double other_input_buffer[],
                       const t_double analog_output_buffer[], const t_double pwm_output_buffer[],
                       const t_boolean digital_output_buffer[], const t_double other_output_buffer[]);
/* Task (board-clocked) I/O: the SDK's signatures. */
t_error hil_task_create_reader_writer(t_card card, t_uint32 samples_in_buffer,
                                      const t_uint32 analog_input_channels[], t_uint32 num_analog_input_channels,
                                      const t_uint32 encoder_input_channels[], t_uint32 num_encoder_input_channels,
                                      const t_uint32 digital_input_lines[], t_uint32 num_digital_input_lines,
                                      const t_uint32 other_input_channels[], t_uint32 num_other_input_channels,
                                      const t_uint32 analog_output_channels[], t_uint32 num_analog_output_channels,
                                      const t_uint32 pwm_output_channels[], t_uint32 num_pwm_output_channels,
                                      const t_uint32 digital_output_lines[], t_uint32 num_digital_output_lines,
                                      const t_uint32 other_output_channels[], t_uint32 num_other_output_channels,
                                      t_task *task);
t_error hil_task_set_buffer_overflow_mode(t_task task, t_buffer_overflow_mode mode);
t_int hil_task_get_buffer_overflows(t_task task);
t_error hil_task_start(t_task task, t_clock clock, t_double frequency, t_uint32 num_samples);
t_error hil_task_read_write(t_task task, t_uint32 num_samples,
                            t_double analog_input_buffer[], t_int32 encoder_input_buffer[],
                            t_boolean digital_input_buffer[], t_double other_input_buffer[],
                            const t_double analog_output_buffer[], const t_double pwm_output_buffer[],
                            const t_boolean digital_output_buffer[], const t_double other_output_buffer[]);
t_error hil_task_write(t_task task, t_uint32 num_samples, const t_double analog_buffer[],
                       const t_double pwm_buffer[], const t_boolean digital_buffer[],
                       const t_double other_buffer[]);
t_error hil_task_stop(t_task task);
t_error hil_task_delete(t_task task);
#endif
