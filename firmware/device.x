/* The board's interrupt handlers, for cortex-m-rt's "device" feature: the
   image's vector table (`__INTERRUPTS` in src/main.rs) names UART0's
   receive interrupt (IRQ 0) only, the one it unmasks; a handler it does
   not define falls to DefaultHandler. */
PROVIDE(UART0RX = DefaultHandler);
