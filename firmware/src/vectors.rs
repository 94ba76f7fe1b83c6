//! The device part of the vector table (cortex-m-rt's feature `device`):
//! IRQ 0, UART0's receive interrupt, alone, as no other is unmasked.
//! Without it the runtime links 240 entries (960 B of flash). `UART0RX` is
//! the image's handler (main.rs), or DefaultHandler (device.x).

unsafe extern "C" {
    fn UART0RX();
}

#[unsafe(link_section = ".vector_table.interrupts")]
#[unsafe(no_mangle)]
static __INTERRUPTS: [unsafe extern "C" fn(); 1] = [UART0RX];
