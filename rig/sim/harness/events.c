/* The events side channel: one text line per event, absolute simulated cycles. Buffered in
 * large chunks because a 1 kHz run writes thousands of lines per simulated second. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "harness.h"

static FILE *ev;

void events_open(const char *path)
{
	ev = fopen(path, "w");
	if (!ev)
		die_usage("cannot write the events file %s; check the directory exists", path);
	setvbuf(ev, NULL, _IOFBF, 1 << 16);
}

void event(const char *fmt, ...)
{
	if (!ev)
		return;
	va_list ap;
	va_start(ap, fmt);
	vfprintf(ev, fmt, ap);
	va_end(ap);
	fputc('\n', ev);
}

/* What is logged so far on disk now: for the rare events a test waits for (an open). */
void events_flush(void)
{
	if (ev)
		fflush(ev);
}

void events_close(void)
{
	if (ev)
		fclose(ev);
	ev = NULL;
}
